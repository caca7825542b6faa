"""Policy iteration on the states seen and predicted so far."""

from __future__ import annotations

import numba
import numpy as np

from rl_agent.planners.base import Discretizer
from rl_agent.planners.tabular import CONVERGENCE, TabularPlanner, Transitions
from rl_common.seeding import SeedLike

#: Evaluation sweeps per improvement step at most.
MAX_STEPS = 10


@numba.njit(cache=True, nogil=True)
def _policy_value(q, policy, ptr, next_ids, probs, row):
    acc = 0.0
    for k in range(ptr[row], ptr[row + 1]):
        n = next_ids[k]
        acc += probs[k] * q[n, policy[n]]
    return acc


@numba.njit(cache=True, nogil=True)
def _policy_iterations(
    q, policy, active, ptr, next_ids, probs, rewards, gamma, iterations, eval_sweeps, tol
):
    """Run up to ``iterations`` of (evaluation, improvement); return (run, converged).

    Evaluation: in-place sweeps of Q(s, policy(s)), at most ``eval_sweeps``, stopping once
    the change is < ``tol``. Improvement: every Q(s, a) is backed up with the policy's
    values and the policy moves to a strictly better action. Converged when the
    evaluation settled and the policy did not change.
    """
    num_actions = q.shape[1]
    for it in range(iterations):
        err = np.inf
        for _ in range(eval_sweeps):
            err = 0.0
            for i in range(active.size):
                s = active[i]
                a = policy[s]
                row = i * num_actions + a
                new = rewards[row] + gamma * _policy_value(q, policy, ptr, next_ids, probs, row)
                change = abs(new - q[s, a])
                if change > err:
                    err = change
                q[s, a] = new
            if err < tol:
                break
        stable = True
        for i in range(active.size):
            s = active[i]
            for a in range(num_actions):
                row = i * num_actions + a
                q[s, a] = rewards[row] + gamma * _policy_value(q, policy, ptr, next_ids, probs, row)
            best = policy[s]
            for a in range(num_actions):
                if q[s, a] > q[s, best] + tol:
                    best = a
            if best != policy[s]:
                policy[s] = best
                stable = False
        if stable and err < tol:
            return it + 1, True
    return iterations, False


class PolicyIteration(TabularPlanner):
    """Modified policy iteration: at most 10 evaluation sweeps per improvement step.

    A state's policy starts at the argmax of its initial Q values and changes only to an
    action better by more than 1e-4 (so ties cannot make it flip for ever). Planning stops
    when an improvement step leaves the policy unchanged after an evaluation that settled
    (change < 1e-4), after ``max_loops`` improvement steps, or after ``max_time`` seconds.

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

    def _solve(self, transitions: Transitions, deadline: float) -> tuple[int, bool]:
        known = self._policy.size
        if known < self.num_states:
            fresh = np.argmax(self.q[known:], axis=1).astype(np.int64)
            self._policy = np.concatenate([self._policy, fresh])
        t = transitions

        def step(n: int) -> tuple[int, bool]:
            done, converged = _policy_iterations(
                self._q,
                self._policy,
                t.active,
                t.ptr,
                t.next_ids,
                t.probs,
                t.rewards,
                self.gamma,
                n,
                self.eval_sweeps,
                CONVERGENCE,
            )
            return int(done), bool(converged)

        return self._iterate(step, self.max_loops, deadline)
