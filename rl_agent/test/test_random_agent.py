import numpy as np
import pytest

from rl_agent import AGENTS, agent_options, make_agent
from rl_common import EnvDescription

DESC = EnvDescription(4, [0.0], [1.0], 0.0, 1.0, True, False, "t")


def test_actions_uniform_and_reproducible():
    agent = make_agent("random", DESC, seed=3)
    actions = [agent.first_action(np.zeros(1))] + [
        agent.next_action(0.0, np.zeros(1)) for _ in range(8000)
    ]
    counts = np.bincount(actions, minlength=4)
    assert counts.min() > 1800 and counts.max() < 2200
    again = make_agent("random", DESC, seed=3)
    assert actions[:50] == [again.first_action(np.zeros(1))] + [
        again.next_action(0.0, np.zeros(1)) for _ in range(49)
    ]
    agent.last_action(1.0)


def test_registry_errors():
    assert "random" in AGENTS and "seed" in agent_options("random")
    with pytest.raises(ValueError, match="unknown agent 'q'; valid names: dyna, modelbased"):
        make_agent("q", DESC)
    with pytest.raises(ValueError, match="unknown option"):
        make_agent("random", DESC, gamma=0.9)
    with pytest.raises(TypeError, match="must be int"):
        make_agent("random", DESC, seed="1")
