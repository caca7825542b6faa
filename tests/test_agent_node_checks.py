"""The agent node's input checks, as functions (no node is started)."""

import numpy as np
import pytest

from rl_agent.nodes.agent_node import misfit, same_description
from rl_common import EnvDescription

TAXI = EnvDescription(6, np.zeros(4), np.array([4.0, 4.0, 4.0, 3.0]), 20.0, 30.0, True,
                      False, "Taxi")
FLAT = EnvDescription(2, np.zeros(1), np.zeros(1), 0.0, 0.0, False, False, "flat")


@pytest.mark.parametrize(
    "description,state,reward,tolerance,why",
    [
        (TAXI, [4.0, 4.0, 4.0, 3.0], -10.0, 0.0, ""),
        (TAXI, [4.0, 0.0, 0.0, 0.0], 20.0, 0.0, ""),
        (TAXI, [4.5, 0.0, 0.0, 0.0], 0.0, 0.0, "feature 0 is 4.5, outside [0, 4]"),
        (TAXI, [8.0, 0.0, 0.0, 0.0], 0.0, 1.0, ""),  # one width (4) beyond: tolerated
        (TAXI, [8.1, 0.0, 0.0, 0.0], 0.0, 1.0, "feature 0 is 8.1"),
        (TAXI, [0.0, 0.0, 0.0, -3.5], 0.0, 1.0, "feature 3 is -3.5, outside [0, 3]"),
        (TAXI, [0.0] * 4, -40.0, 1.0, ""),
        (TAXI, [0.0] * 4, -40.5, 1.0, "reward -40.5 is outside [-10, 20]"),
        (TAXI, [0.0] * 4, 3e38, 100.0, "reward 3e+38 is outside"),
        (TAXI, [0.0] * 3, 0.0, 100.0, "3 features; the environment has 4"),
        # a width under 1 counts as 1
        (FLAT, [1.0], 1.0, 1.0, ""),
        (FLAT, [1.5], 0.0, 1.0, "feature 0 is 1.5, outside [0, 0]"),
        (FLAT, [0.0], -1.5, 1.0, "reward -1.5 is outside [0, 0]"),
    ],
)
def test_misfit(description, state, reward, tolerance, why):
    got = misfit(description, np.array(state), reward, tolerance)
    assert got.startswith(why) if why else got == ""


def test_same_description_compares_every_field():
    assert same_description(TAXI, EnvDescription(6, np.zeros(4), TAXI.max_state.copy(), 20.0,
                                                 30.0, True, False, "Taxi"))
    for changed in (
        {"num_actions": 5}, {"max_state": np.full(4, 4.0)}, {"max_reward": 21.0},
        {"reward_range": 31.0}, {"episodic": False}, {"stochastic": True}, {"title": "Cab"},
    ):
        fields = {"num_actions": 6, "min_state": np.zeros(4), "max_state": TAXI.max_state,
                  "max_reward": 20.0, "reward_range": 30.0, "episodic": True,
                  "stochastic": False, "title": "Taxi"} | changed
        assert not same_description(TAXI, EnvDescription(**fields)), changed
