import numpy as np
import pytest

from rl_common import EnvDescription, Experience


def test_experience_normalises_types():
    exp = Experience([1, 2], np.int64(3), np.float32(-1.5), (2, 2), 0)
    assert exp.state.dtype == np.float64 and exp.next_state.tolist() == [2.0, 2.0]
    assert type(exp.action) is int and exp.action == 3
    assert type(exp.reward) is float and exp.reward == -1.5
    assert exp.terminal is False


@pytest.mark.parametrize(
    "state,next_state,reward,match",
    [
        ([1.0, np.nan], [1.0, 1.0], 0.0, "finite"),
        ([1.0], [1.0, 2.0], 0.0, "differ in length"),
        ([[1.0]], [[1.0]], 0.0, "one-dimensional"),
        ([1.0], [1.0], float("inf"), "reward must be finite"),
        (["a"], [1.0], 0.0, "sequence of numbers"),
    ],
)
def test_experience_rejects_bad_input(state, next_state, reward, match):
    with pytest.raises(ValueError, match=match):
        Experience(state, 0, reward, next_state, False)


def test_description_derived_values():
    desc = EnvDescription(6, [0, 0], [4, 3], 20.0, 30.0, True, False, "t")
    assert desc.num_states == 2
    assert desc.min_reward == -10.0


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"min_state": [1.0], "max_state": [0.0]}, "exceeds"),
        ({"min_state": [0.0], "max_state": [1.0, 2.0]}, "differ in length"),
        ({"num_actions": 0}, "num_actions"),
        ({"num_actions": 10**9}, r"num_actions must be in \[1, 65536\], got 1000000000"),
        ({"num_actions": 2**31 - 1}, "num_actions must be in"),
        ({"min_state": [], "max_state": []}, "at least one feature"),
        ({"reward_range": -1.0}, "reward_range"),
        ({"max_reward": float("nan")}, "finite"),
    ],
)
def test_description_rejects_bad_input(kwargs, match):
    base = dict(
        num_actions=2, min_state=[0.0], max_state=[1.0], max_reward=0.0,
        reward_range=1.0, episodic=True, stochastic=False,
    )
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        EnvDescription(**base)


def test_description_takes_at_most_65536_actions():
    assert EnvDescription(65536, [0.0], [1.0], 0.0, 1.0, True, False).num_actions == 65536
    with pytest.raises(ValueError, match="65536"):
        EnvDescription(65537, [0.0], [1.0], 0.0, 1.0, True, False)
