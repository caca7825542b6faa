"""Policy iteration on the states seen and predicted so far."""

from __future__ import annotations

import numba
import numpy as np

from rl_agent.planners.base import Discretizer
from rl_agent.planners.tabular import (
    CONVERGENCE,
    TabularPlanner,
    Transitions,
    mark_predecessors,
)
from rl_common.seeding import SeedLike

#: Evaluation sweeps per improvement step at most.
MAX_STEPS = 10


@numba.njit(cache=True, nogil=True)
def _policy_backup(t, q, policy, gamma, row):
    """Return ``row``'s reward plus ``gamma`` times its next states' values under ``policy``."""
    acc = 0.0
    for k in range(t.start[row], t.start[row] + t.size[row]):
        n = t.next_ids[k]
        acc += t.probs[k] * q[n, policy[n]]
    return t.rewards[row] + gamma * acc


@numba.njit(cache=True, nogil=True)
def _settle(t, drift, mark, s, change, tol, num_actions):
    """Add ``change`` of ``s``'s policy value to its drift; above ``tol``, mark predecessors."""
    drift[s] += change
    if drift[s] > tol:
        drift[s] = 0.0
        mark_predecessors(t, mark, s, num_actions)


@numba.njit(cache=True, nogil=True)
def _policy_iterations(t, q, policy, mark, improve, drift, gamma, iterations, eval_sweeps, tol):
    """Run up to ``iterations`` of (evaluation, improvement); return (run, backups, converged).

    Evaluation: in-place sweeps of Q(s, policy(s)) over the marked states, at most
    ``eval_sweeps``, until none is marked; a state whose policy value moves by more than
    ``tol`` (summed over the moves not passed on yet) marks its predecessors, and an
    evaluated state is flagged in ``improve``. Improvement: every Q(s, a) of the flagged
    states is backed up with the policy's values and the policy moves to an action better by
    more than ``tol``; a changed policy value marks the predecessors likewise. Converged
    when no state is marked and the policy did not change.
    """
    num_actions = q.shape[1]
    active = t.active
    updates = 0
    for it in range(iterations):
        for _ in range(eval_sweeps):
            touched = False
            for i in range(active.size):
                s = active[i]
                if not mark[s]:
                    continue
                mark[s] = False
                improve[s] = True
                touched = True
                a = policy[s]
                before = q[s, a]
                q[s, a] = _policy_backup(t, q, policy, gamma, s * num_actions + a)
                updates += 1
                _settle(t, drift, mark, s, abs(q[s, a] - before), tol, num_actions)
            if not touched:
                break
        stable = True
        for i in range(active.size):
            s = active[i]
            if not improve[s]:
                continue
            improve[s] = False
            before = q[s, policy[s]]
            for a in range(num_actions):
                q[s, a] = _policy_backup(t, q, policy, gamma, s * num_actions + a)
            updates += num_actions
            best = policy[s]
            for a in range(num_actions):
                if q[s, a] > q[s, best] + tol:
                    best = a
            if best != policy[s]:
                policy[s] = best
                stable = False
            _settle(t, drift, mark, s, abs(q[s, best] - before), tol, num_actions)
        if stable:
            settled = True
            for i in range(active.size):
                if mark[active[i]]:
                    settled = False
                    break
            if settled:
                return it + 1, updates, True
    return iterations, updates, False


class PolicyIteration(TabularPlanner):
    """Modified policy iteration: at most 10 evaluation sweeps per improvement step.

    A state's policy starts at the argmax of its initial Q values and changes only to an
    action better by more than 1e-4 (so ties cannot make it flip for ever). Planning stops
    when an improvement step leaves the policy unchanged after an evaluation that settled
    (change < 1e-4), after ``max_loops`` improvement steps, or after ``max_time`` seconds.
    Each call starts from the last call's values and policy, and evaluates and improves
    only the states that may have changed: on the first call every state, later those
    whose predictions changed or that joined the planned set, and the predecessors of any
    state whose value under the policy moved by more than 1e-4 (smaller moves add up).

    Args:
        num_actions: number of discrete actions.
        gamma: discount factor in [0, 1].
        max_loops: improvement steps per planning call at most (>= 1).
        max_time: seconds per planning call at most (model queries included).
        discretizer: bins for continuous states (None: states as they are).
        min_state: lower feature bounds (default: the discretizer's, else none).
        max_state: upper feature bounds (as ``min_state``).
        eval_sweeps: evaluation sweeps per improvement step at most (>= 1).
        seed: seed of the planner's random stream.

    Raises:
        ValueError: for invalid arguments (see :class:`TabularPlanner`), or ``max_loops``
            or ``eval_sweeps`` < 1.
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
        eval_sweeps: int = MAX_STEPS,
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
        if max_loops < 1 or eval_sweeps < 1:
            raise ValueError(f"max_loops and eval_sweeps must be >= 1: {max_loops}, {eval_sweeps}")
        self.max_loops = int(max_loops)
        self.eval_sweeps = int(eval_sweeps)
        self._policy = np.zeros(0, dtype=np.int64)
        #: states evaluated since their last improvement.
        self._improve = np.zeros(0, dtype=np.bool_)

    def _solve(self, transitions: Transitions, deadline: float) -> tuple[int, int, bool]:
        known = self._policy.size
        if known < self.num_states:
            fresh = np.argmax(self.q[known:], axis=1).astype(np.int64)
            self._policy = np.concatenate([self._policy, fresh])
        if self._improve.size < self._q.shape[0]:
            grown = np.zeros(self._q.shape[0], dtype=np.bool_)
            grown[: self._improve.size] = self._improve
            self._improve = grown
        active = transitions.active
        if not (self._mark[active].any() or self._improve[active].any()):
            return 0, 0, True

        def step(n: int) -> tuple[int, int, bool]:
            done, updates, converged = _policy_iterations(
                transitions, self._q, self._policy, self._mark, self._improve, self._drift,
                self.gamma, n, self.eval_sweeps, CONVERGENCE,
            )
            return int(done), int(updates), bool(converged)

        return self._iterate(step, self.max_loops, deadline)
