"""Prioritized sweeping on the states seen and predicted so far."""

from __future__ import annotations

import heapq

import numba
import numpy as np

from rl_agent.planners.base import Discretizer
from rl_agent.planners.tabular import TabularPlanner, Transitions, backup
from rl_common.seeding import SeedLike

#: A Q change larger than this puts the state on the queue.
THRESHOLD = 0.01


@numba.njit(cache=True, nogil=True)
def _sweep(t, q, mark, pending, gamma, threshold, budget):
    """Back up the marked states, then the predecessors of the queued ones, largest first.

    ``pending[s]`` is the change that queued ``s`` (0: not queued); it carries the queue
    from one call to the next. Every action of each marked state is backed up first (all
    of them, whatever the budget); a state whose Q changes by more than ``threshold``
    is queued by that change. Then, while the queue is not empty and fewer than ``budget``
    backups ran, the state with the largest change is taken off and every row leading to
    it is backed up, queueing its state likewise.

    Returns the backups run, twice (they are this algorithm's loops), and whether the
    queue ran empty (converged).
    """
    num_actions = q.shape[1]
    updates = 0
    heap = [(0.0, np.int64(0))]
    heap.pop()
    for i in range(t.active.size):
        s = t.active[i]
        if mark[s]:
            mark[s] = False
            change = 0.0
            for a in range(num_actions):
                new = backup(t, q, gamma, s * num_actions + a)
                change = max(change, abs(new - q[s, a]))
                q[s, a] = new
            updates += num_actions
            if change > threshold and change > pending[s]:
                pending[s] = change
        if pending[s] > 0.0:
            heap.append((-pending[s], s))
    heapq.heapify(heap)
    while len(heap) > 0:
        neg, s = heapq.heappop(heap)
        if pending[s] != -neg:
            continue
        pending[s] = 0.0
        for k in range(t.pred_ptr[s], t.pred_ptr[s + 1]):
            if updates >= budget:
                pending[s] = max(pending[s], -neg)
                return updates, updates, False
            row = t.pred_rows[k]
            p, a = row // num_actions, row % num_actions
            new = backup(t, q, gamma, row)
            change = abs(new - q[p, a])
            q[p, a] = new
            updates += 1
            if change > threshold and change > pending[p]:
                pending[p] = change
                heapq.heappush(heap, (-change, p))
    return updates, updates, True


class PrioritizedSweeping(TabularPlanner):
    """Prioritized sweeping: back up the predecessors of the states whose values changed.

    Each planning call first backs up every action of the states whose predictions
    changed or that joined the planned set (every state on the first call); the states
    whose Q changed by more than 0.01 go on a queue by the size of the change. The state
    with the largest change is taken off, and every (state, action) predicted to lead to it
    is backed up; those that change by more than 0.01 put their state on the queue.
    Planning stops when the queue is empty, after ``max_updates`` backups (the first backups
    of the changed states always run) or after ``max_time`` seconds; the queue left then is
    taken up by the next call. Values start from the last call's.

    Args:
        num_actions: number of discrete actions.
        gamma: discount factor in [0, 1].
        max_updates: backups per planning call at most (>= 1).
        max_time: seconds per planning call at most (model queries included).
        discretizer: bins for continuous states (None: states as they are).
        min_state: lower feature bounds (default: the discretizer's, else none).
        max_state: upper feature bounds (as ``min_state``).
        threshold: the Q change that queues a state (> 0).
        seed: seed of the planner's random stream.

    Raises:
        ValueError: for invalid arguments (see :class:`TabularPlanner`), ``max_updates`` < 1
            or ``threshold`` <= 0.
    """

    def __init__(
        self,
        num_actions: int,
        *,
        gamma: float = 0.99,
        max_updates: int = 10_000_000,
        max_time: float = 10.0,
        discretizer: Discretizer | None = None,
        min_state: np.ndarray | None = None,
        max_state: np.ndarray | None = None,
        threshold: float = THRESHOLD,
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
        if max_updates < 1:
            raise ValueError(f"max_updates must be >= 1, got {max_updates}")
        if not threshold > 0:
            raise ValueError(f"threshold must be > 0, got {threshold}")
        self.max_updates = int(max_updates)
        self.threshold = float(threshold)
        self._pending = np.zeros(0)

    def _solve(self, transitions: Transitions, deadline: float) -> tuple[int, int, bool]:
        if self._pending.size < self._q.shape[0]:
            grown = np.zeros(self._q.shape[0])
            grown[: self._pending.size] = self._pending
            self._pending = grown

        def step(n: int) -> tuple[int, int, bool]:
            done, updates, converged = _sweep(
                transitions, self._q, self._mark, self._pending, self.gamma, self.threshold, n
            )
            return int(done), int(updates), bool(converged)

        return self._iterate(step, self.max_updates, deadline)
