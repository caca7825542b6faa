"""Value iteration on the states seen and predicted so far."""

from __future__ import annotations

import numpy as np

from rl_agent.planners.base import Discretizer
from rl_agent.planners.tabular import CONVERGENCE, TabularPlanner, Transitions, value_sweeps
from rl_common.seeding import SeedLike


class ValueIteration(TabularPlanner):
    """In-place (Gauss-Seidel) value iteration, re-run after every model change.

    Each sweep backs up the states that may have changed: on the first plan every state,
    later the states whose predictions changed or that joined the planned set, and the
    predecessors of any state whose value moved by more than 1e-4 (changes too small to
    pass on add up until they are not). Values start from the last plan's. Sweeps run
    until no state is left to back up, for at most ``max_loops`` sweeps and ``max_time``
    seconds per planning call, so that values that never settle (gamma 1 on a rewarding
    cycle, say) cannot keep it running (the original had no time cap); states left to back
    up then are the first of the next call.

    Args:
        num_actions: number of discrete actions.
        gamma: discount factor in [0, 1].
        max_loops: sweeps per planning call at most (>= 1).
        max_time: seconds per planning call at most (model queries included).
        discretizer: bins for continuous states (None: states as they are).
        min_state: lower feature bounds (default: the discretizer's, else none).
        max_state: upper feature bounds (as ``min_state``).
        seed: seed of the planner's random stream.

    Raises:
        ValueError: for invalid arguments (see :class:`TabularPlanner`), or ``max_loops`` < 1.
    """

    def __init__(
        self,
        num_actions: int,
        *,
        gamma: float = 0.99,
        max_loops: int = 500000,
        max_time: float = 10.0,
        discretizer: Discretizer | None = None,
        min_state: np.ndarray | None = None,
        max_state: np.ndarray | None = None,
        seed: SeedLike = None,
    ) -> None:
        super().__init__(
            num_actions,
            gamma=gamma,
            max_time=max_time,
            discretizer=discretizer,
            min_state=min_state,
            max_state=max_state,
            seed=seed,
        )
        if max_loops < 1:
            raise ValueError(f"max_loops must be >= 1, got {max_loops}")
        self.max_loops = int(max_loops)

    def _solve(self, transitions: Transitions, deadline: float) -> tuple[int, int, bool]:
        def sweep(n: int) -> tuple[int, int, bool]:
            done, updates, converged = value_sweeps(
                transitions, self._q, self._mark, self._drift, self.gamma, n, CONVERGENCE
            )
            return int(done), int(updates), bool(converged)

        return self._iterate(sweep, self.max_loops, deadline)
