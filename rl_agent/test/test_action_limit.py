"""What allocates per action refuses more than MAX_ACTIONS with one clear error."""

import pytest

from rl_agent.agents.qtable import QTable
from rl_agent.planners.uct import UCT
from rl_agent.planners.value_iteration import ValueIteration

BUILDERS = {
    "qtable": QTable,
    "uct": lambda n: UCT(n, max_time=None, max_rollouts=1),
    "value iteration": ValueIteration,
}


@pytest.mark.parametrize("build", BUILDERS.values(), ids=BUILDERS)
@pytest.mark.parametrize("num_actions", [10**9, 2**31 - 1, 65537])
def test_too_many_actions_are_a_value_error_not_a_memory_error(build, num_actions):
    limit = rf"num_actions must be in \[1, 65536\], got {num_actions}"
    with pytest.raises(ValueError, match=limit):
        build(num_actions)


@pytest.mark.parametrize("build", BUILDERS.values(), ids=BUILDERS)
def test_the_limit_itself_is_taken(build):
    build(65536)

