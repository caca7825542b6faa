import csv

import numpy as np
import pytest
from scipy import stats

from rl_experiment import resolve
from rl_experiment.plot import plot_curve
from rl_experiment.results import COLUMNS, RunWriter, read_rewards, summarize, write_summary
from rl_experiment.runner import Episode


def test_writer_puts_the_header_first_and_flushes_every_row(tmp_path):
    path = tmp_path / "seed-1.csv"
    config = resolve("qlearner", "taxi", {})
    with RunWriter(path, config, 1) as writer:
        assert path.read_bytes() == ",".join(COLUMNS).encode() + b"\r\n"
        writer.write(Episode(1, -12.5, 7, 0.0012345))
        with open(path, newline="") as f:
            (row,) = list(csv.DictReader(f))
    assert row == {"seed": "1", "episode": "1", "reward": "-12.5", "steps": "7",
                   "wall_seconds": "0.001234", "agent": "qlearner", "env": "taxi",
                   "options_hash": config.options_hash}
    assert read_rewards(path).tolist() == [-12.5]


def test_rewards_round_trip_exactly(tmp_path):
    path = tmp_path / "r.csv"
    values = [0.1 + 0.2, -1 / 3, 1e-17, 123456789.123]
    with RunWriter(path, resolve("qlearner", "taxi", {}), 0) as writer:
        for i, value in enumerate(values):
            writer.write(Episode(i + 1, value, 1, 0.0))
    assert read_rewards(path).tolist() == values


def test_summary_mean_and_t_interval(tmp_path):
    rewards = [np.array([1.0, 2.0, 3.0]), np.array([3.0, 4.0, 8.0, 9.0]), np.array([2.0, 0.0, 1.0])]
    summary = summarize(rewards)
    assert summary.seeds == 3 and summary.mean.tolist() == [2.0, 2.0, 4.0]
    column = np.array([3.0, 8.0, 1.0])
    half = stats.t.ppf(0.975, 2) * column.std(ddof=1) / np.sqrt(3)
    assert summary.ci95[2] == pytest.approx(half)
    write_summary(tmp_path / "s.csv", summary)
    with open(tmp_path / "s.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["episode"] for r in rows] == ["1", "2", "3"] and rows[0]["seeds"] == "3"
    assert np.isnan(summarize(rewards[:1]).ci95).all()


@pytest.mark.parametrize("seeds", [1, 4])
def test_plot_writes_a_png(tmp_path, seeds):
    rng = np.random.default_rng(0)
    summary = summarize([rng.normal(size=20).cumsum() for _ in range(seeds)])
    plot_curve(tmp_path / "curve.png", summary, "qlearner on taxi")
    data = (tmp_path / "curve.png").read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) > 5000
