import csv

import pytest
import ray

from rl_experiment import resolve
from rl_experiment.cli import main
from rl_experiment.progress import Progress
from rl_experiment.results import run_path
from rl_experiment.sweep import TrialError, run_local, run_ray, run_trial


def without_wall(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_seconds"} for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def config():
    return resolve("qlearner", "taxi", {"alpha": 0.2}, nepisodes=8, seeds=(3, 1, 2))


@pytest.fixture(scope="module")
def sequential(config, tmp_path_factory):
    out = tmp_path_factory.mktemp("sequential")
    for seed in config.seeds:
        run_trial(config, seed, out)
    return {seed: without_wall(run_path(out, seed)) for seed in config.seeds}


@pytest.mark.parametrize("workers", [1, 2])
def test_local_workers_write_what_sequential_runs_write(config, sequential, tmp_path, workers):
    progress = Progress(24)
    run_local(config, tmp_path, workers, progress)
    assert progress.done == 24
    for seed in config.seeds:
        assert without_wall(run_path(tmp_path, seed)) == sequential[seed]
    assert len({row["reward"] for rows in sequential.values() for row in rows}) > 3


def test_a_failing_trial_is_reported_with_its_traceback(tmp_path):
    config = resolve("savedpolicy", "taxi", {"filename": str(tmp_path / "none.npz")}, seeds=(1, 2))
    with pytest.raises(TrialError, match=r"(?s)the trial of seed \d failed:.*Traceback"):
        run_local(config, tmp_path, 2, Progress(2))


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_backend_writes_what_sequential_runs_write(config, sequential, tmp_path, local_ray):
    progress = Progress(24)
    run_ray(config, tmp_path, 2, progress)
    assert progress.done == 24
    for seed in config.seeds:
        assert without_wall(run_path(tmp_path, seed)) == sequential[seed]
    bad = resolve("savedpolicy", "taxi", {"filename": str(tmp_path / "x.npz")})
    (tmp_path / "bad").mkdir()
    with pytest.raises(TrialError, match="seed 1 failed"):
        run_ray(bad, tmp_path / "bad", 2, Progress(1))
    assert ray.is_initialized()  # run_ray leaves an instance it did not start running


def test_command_with_ray_backend(config, sequential, tmp_path, local_ray, capsys):
    argv = ["--agent", "qlearner", "--env", "taxi", "--alpha", "0.2", "--nepisodes", "8",
            "--seeds", "1,3", "--backend", "ray", "--out", str(tmp_path)]
    assert main(argv) == 0
    for seed in (1, 3):
        assert without_wall(run_path(tmp_path, seed)) == sequential[seed]
    assert len(capsys.readouterr().out.splitlines()) == 9
