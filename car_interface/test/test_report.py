"""The demo's report: learned episode, CSV reading, the reference level and the plot."""

import numpy as np
import pytest

from car_interface.reference import lookahead_action, reference_reward
from car_interface.report import learned_episode, main, read_rewards
from rl_env.envs.carvelocity import NOTHING, THROTTLE_UP, CarVelocity


def test_learned_episode_needs_three_in_a_row_within_the_margin():
    rewards = np.array([-900, -250, -500, -260, -270, -240, -600])
    assert learned_episode(rewards, -200.0, margin=100.0) == 4
    assert learned_episode(rewards, -200.0, margin=10.0) is None
    assert learned_episode(rewards[:5], -200.0, margin=100.0) is None


def test_the_reference_controller_speeds_up_and_beats_doing_nothing():
    idle = CarVelocity(start=2, target=5, lag=True, seed=0)
    while idle.throttle_target != 0.0:
        idle.reset()
    assert lookahead_action(idle) == THROTTLE_UP
    nothing = sum(idle.apply(NOTHING) for _ in range(100))
    assert reference_reward() > nothing + 100


def test_report_reads_the_csv_and_writes_the_plot(tmp_path, capsys):
    path = tmp_path / "run.csv"
    path.write_text("episode,reward,steps\n1,-1500.5,100\n2,-250,100\n")
    np.testing.assert_array_equal(read_rewards(path), [-1500.5, -250.0])
    png = tmp_path / "curve.png"
    assert main([str(path), "--png", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out
    assert "run: not learned" in out and "rewards -1500 -250" in out


def test_report_names_runs_of_the_same_file_name_by_their_paths(tmp_path, capsys):
    for seed in (1, 2):  # ./scripts/demo.sh --out DIR writes DIR/car_demo.csv
        (tmp_path / f"seed{seed}").mkdir()
        (tmp_path / f"seed{seed}" / "car_demo.csv").write_text(f"episode,reward\n1,-{seed}00\n")
    paths = [str(tmp_path / f"seed{seed}" / "car_demo.csv") for seed in (1, 2)]
    assert main(paths) == 0
    out = capsys.readouterr().out
    assert f"{paths[0]}: not learned" in out and f"{paths[1]}: not learned" in out
    assert "rewards -100" in out and "rewards -200" in out
    assert main([paths[0], paths[0]]) == 2
    assert "is given twice" in capsys.readouterr().err


def test_report_rejects_a_file_without_rewards(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("episode,steps\n")
    with pytest.raises(ValueError, match="no episodes"):
        read_rewards(path)
    assert main([str(path)]) == 1
