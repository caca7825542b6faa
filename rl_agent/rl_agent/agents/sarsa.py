"""Sarsa(lambda) with replacing eligibility traces (the release's ``sarsa`` agent)."""

from __future__ import annotations

import numba
import numpy as np

from rl_agent.agents.qtable import StateKey, TabularQAgent, epsilon_greedy
from rl_common import EnvDescription, Experience
from rl_common.seeding import SeedLike

#: Traces below this are dropped, so each step touches only the recent pairs.
TRACE_CUTOFF = 1e-10


@numba.njit(cache=True, nogil=True)
def _sarsa_step(q, rows, traces, count, row, reward, sid, alpha, gamma, decay, epsilon, u):
    """Back up one TD error along the traces; return (next action, traces kept).

    ``row`` is the flat (state, action) index of the pair just left, ``sid`` the next
    state's row (-1 at the end of the episode: target ``reward``, no next action). The
    next action is epsilon-greedy from the uniform draw ``u``; ``delta = target - Q(row)``
    goes to every traced pair, the traces decay by ``decay`` (those below
    :data:`TRACE_CUTOFF` are dropped, the others moved to the front), and the next pair's
    trace is set to 1 (``rows`` must have room for one more).
    """
    num_actions = q.shape[1]
    target = reward
    action = -1
    if sid >= 0:
        action = epsilon_greedy(q, sid, epsilon, u)
        target += gamma * q[sid, action]
    delta = target - q[row // num_actions, row % num_actions]
    kept = 0
    for i in range(count):
        r = rows[i]
        q[r // num_actions, r % num_actions] += alpha * traces[i] * delta
        trace = traces[i] * decay
        if trace >= TRACE_CUTOFF:
            rows[kept] = r
            traces[kept] = trace
            kept += 1
    if sid >= 0:
        nxt = sid * num_actions + action
        for i in range(kept):
            if rows[i] == nxt:
                traces[i] = 1.0
                return action, kept
        rows[kept] = nxt
        traces[kept] = 1.0
        kept += 1
    return action, kept


class Sarsa(TabularQAgent):
    """On-policy Sarsa(lambda) on a table keyed by exact states.

    Every step computes one TD error for the pair just left,
    ``delta = r + gamma * Q(s', a') - Q(s, a)`` (``delta = r - Q(s, a)`` on the step that
    ends the episode), and applies that same ``delta`` to every traced pair:
    ``Q(x, b) += alpha * e(x, b) * delta``. (The original release instead recomputed the
    error per pair against each pair's own value, which is not Sarsa(lambda).) Traces are
    replacing: the pair chosen gets ``e = 1``; all traces then decay by ``gamma * lambda_``
    after each update, are dropped below :data:`TRACE_CUTOFF`, and are cleared at the start
    and end of each episode. Actions are epsilon-greedy, ties broken at random.

    Seed experiences carry no next action, so :meth:`seed_with` uses the expected Sarsa
    target under the epsilon-greedy policy, ``r + gamma * ((1 - epsilon) * max Q(s') +
    epsilon * mean Q(s'))``, or ``r`` for a terminal experience; seeding leaves no traces.

    Args:
        description: the environment's description.
        alpha: learning rate.
        gamma: discount factor.
        epsilon: probability of a uniformly random action.
        lambda_: trace-decay parameter (the option ``lambda`` of the original release).
        initialvalue: value of every action in a state seen for the first time.
        seed: seed of the agent's random stream.
    """

    name = "sarsa"

    def __init__(
        self,
        description: EnvDescription,
        *,
        alpha: float = 0.3,
        gamma: float = 0.99,
        epsilon: float = 0.1,
        lambda_: float = 0.1,
        initialvalue: float = 0.0,
        seed: SeedLike = None,
    ) -> None:
        if not 0.0 <= lambda_ <= 1.0:
            raise ValueError(f"lambda_ must be in [0, 1], got {lambda_}")
        super().__init__(
            description,
            alpha=alpha,
            gamma=gamma,
            epsilon=epsilon,
            initialvalue=initialvalue,
            seed=seed,
        )
        self.lambda_ = float(lambda_)
        #: traced pairs (flat state-action indices) and their traces, the first
        #: ``_traced`` entries.
        self._trace_rows = np.empty(16, dtype=np.int64)
        self._trace_values = np.empty(16)
        self._traced = 0

    def options(self) -> dict:
        """Return the agent's options as JSON-ready scalars, by option name."""
        return {**super().options(), "lambda": self.lambda_}

    @property
    def traces(self) -> dict[tuple[StateKey, int], float]:
        """The eligibility traces by (state, action)."""
        n = self.num_actions
        return {
            (self.q.keys[row // n], row % n): value
            for row, value in zip(
                self._trace_rows[: self._traced].tolist(),
                self._trace_values[: self._traced].tolist(),
                strict=True,
            )
        }

    def update(self, experience: Experience) -> None:
        """Move ``Q(s, a)`` a step ``alpha`` toward the expected Sarsa target.

        Raises:
            ValueError: if a state is invalid or the action is out of range.
        """
        sid, action, nxt = self.experience_indices(experience)
        q = self.q.values
        target = experience.reward
        if nxt >= 0:
            expected = (1.0 - self.epsilon) * q[nxt].max() + self.epsilon * q[nxt].mean()
            target += self.gamma * float(expected)
        q[sid, action] += self.alpha * (target - q[sid, action])

    def _step(self, reward: float, sid: int) -> int:
        """Back up the step from the last pair to row ``sid`` (-1: the end); return the action."""
        prev, action = self._previous()
        if self._traced == self._trace_rows.size:
            self._trace_rows = np.concatenate([self._trace_rows, self._trace_rows])
            self._trace_values = np.concatenate([self._trace_values, self._trace_values])
        nxt_action, self._traced = _sarsa_step(
            self.q.values,
            self._trace_rows,
            self._trace_values,
            self._traced,
            prev * self.num_actions + action,
            float(reward),
            sid,
            self.alpha,
            self.gamma,
            self.gamma * self.lambda_,
            self.epsilon,
            self.uniforms.draw() if sid >= 0 else 0.0,
        )
        return int(nxt_action)

    def first_action(self, state: np.ndarray) -> int:
        """Clear the traces and return an epsilon-greedy action for the start ``state``."""
        sid = self.state_index(state)
        action = self.choose(sid)
        self._trace_rows[0] = sid * self.num_actions + action
        self._trace_values[0] = 1.0
        self._traced = 1
        self._last = (sid, action)
        return action

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Choose the next action, then back up one TD error along the traces."""
        sid = self.state_index(state)
        action = self._step(reward, sid)
        self._last = (sid, action)
        return action

    def last_action(self, reward: float) -> None:
        """Back up the terminal TD error ``r - Q(s, a)`` and clear the traces."""
        self._step(reward, -1)
        self._traced = 0
        self._last = None

    def _restart(self) -> None:
        self._traced = 0
        self._last = None
