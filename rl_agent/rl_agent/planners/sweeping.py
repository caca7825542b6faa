"""Prioritized sweeping on the states seen and predicted so far."""

from __future__ import annotations

import heapq
import time

import numpy as np

from rl_agent.planners.base import Discretizer
from rl_agent.planners.tabular import TabularPlanner, Transitions, expected_max, value_sweeps
from rl_common.seeding import SeedLike

#: A Q change larger than this puts the state on the queue.
THRESHOLD = 0.01
#: Updates between two looks at the clock.
_CLOCK_EVERY = 256


class PrioritizedSweeping(TabularPlanner):
    """Prioritized sweeping: back up the predecessors of the states whose values changed.

    Each planning call first backs up every (state, action) once; the states whose Q
    changed by more than 0.01 go on a queue by the size of the change. The state with the
    largest change is taken off, and every (state, action) predicted to lead to it is backed
    up; those that change by more than 0.01 put their state on the queue. Planning stops
    when the queue is empty, after ``max_updates`` backups (the first full pass always runs)
    or after ``max_time`` seconds.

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

    def _solve(self, transitions: Transitions, deadline: float) -> tuple[int, bool]:
        t = transitions
        q = self._q
        nact = self.num_actions
        if t.active.size == 0:
            return 0, True
        if time.perf_counter() > deadline:
            return 0, False
        predecessors: dict[int, list[int]] = {}
        for row in range(t.active.size * nact):
            for nid in set(t.next_ids[t.ptr[row] : t.ptr[row + 1]].tolist()):
                predecessors.setdefault(nid, []).append(row)
        before = q[t.active].copy()
        value_sweeps(q, t.active, t.ptr, t.next_ids, t.probs, t.rewards, self.gamma, 1, 0.0)
        changes = np.abs(q[t.active] - before).max(axis=1)
        updates = t.active.size * nact
        queued: dict[int, float] = {}
        heap: list[tuple[float, int]] = []
        for sid, change in zip(t.active.tolist(), changes.tolist(), strict=True):
            if change > self.threshold:
                queued[sid] = change
                heap.append((-change, sid))
        heapq.heapify(heap)
        while heap:
            neg, sid = heapq.heappop(heap)
            if queued.get(sid) != -neg:
                continue
            del queued[sid]
            for row in predecessors.get(sid, ()):
                if updates >= self.max_updates:
                    return updates, False
                i, a = divmod(row, nact)
                pid = int(t.active[i])
                new = t.rewards[row] + self.gamma * expected_max(q, t.ptr, t.next_ids, t.probs, row)
                change = abs(new - q[pid, a])
                q[pid, a] = new
                updates += 1
                if change > self.threshold and change > queued.get(pid, 0.0):
                    queued[pid] = change
                    heapq.heappush(heap, (-change, pid))
                if updates % _CLOCK_EVERY == 0 and time.perf_counter() > deadline:
                    return updates, False
        return updates, True
