"""Sarsa(lambda) with replacing eligibility traces (the release's ``sarsa`` agent)."""

from __future__ import annotations

import numpy as np

from rl_agent.agents.qtable import StateKey, TabularQAgent, state_key
from rl_common import EnvDescription, Experience
from rl_common.seeding import SeedLike

#: Traces below this are dropped, so each step touches only the recent pairs.
TRACE_CUTOFF = 1e-10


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
        self.traces: dict[tuple[StateKey, int], float] = {}
        self._last: tuple[StateKey, int] | None = None

    def options(self) -> dict:
        """Return the agent's options as JSON-ready scalars, by option name."""
        return {**super().options(), "lambda": self.lambda_}

    def update(self, experience: Experience) -> None:
        """Move ``Q(s, a)`` a step ``alpha`` toward the expected Sarsa target."""
        target = experience.reward
        if not experience.terminal:
            nxt = self.q.row(state_key(experience.next_state))
            expected = (1.0 - self.epsilon) * nxt.max() + self.epsilon * nxt.mean()
            target += self.gamma * float(expected)
        row = self.q.row(state_key(experience.state))
        row[experience.action] += self.alpha * (target - row[experience.action])

    def _backup(self, delta: float) -> None:
        """Apply ``delta`` to every traced pair, then decay the traces."""
        decay = self.gamma * self.lambda_
        for pair, trace in list(self.traces.items()):
            self.q.row(pair[0])[pair[1]] += self.alpha * trace * delta
            trace *= decay
            if trace < TRACE_CUTOFF:
                del self.traces[pair]
            else:
                self.traces[pair] = trace

    def _previous(self) -> tuple[StateKey, int]:
        if self._last is None:
            raise RuntimeError("call first_action before next_action or last_action")
        return self._last

    def _act(self, key: StateKey, values: np.ndarray) -> int:
        action = self.choose(values)
        self.traces[(key, action)] = 1.0
        self._last = (key, action)
        return action

    def first_action(self, state: np.ndarray) -> int:
        """Clear the traces and return an epsilon-greedy action for the start ``state``."""
        self.traces.clear()
        return self._act(*self.values(state))

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Choose the next action, then back up one TD error along the traces."""
        key, action = self._previous()
        next_key, values = self.values(state)
        next_action = self.choose(values)
        delta = reward + self.gamma * values[next_action] - self.q.row(key)[action]
        self._backup(float(delta))
        self.traces[(next_key, next_action)] = 1.0
        self._last = (next_key, next_action)
        return next_action

    def last_action(self, reward: float) -> None:
        """Back up the terminal TD error ``r - Q(s, a)`` and clear the traces."""
        key, action = self._previous()
        self._backup(float(reward - self.q.row(key)[action]))
        self.traces.clear()
        self._last = None

    def _restart(self) -> None:
        self.traces.clear()
        self._last = None
