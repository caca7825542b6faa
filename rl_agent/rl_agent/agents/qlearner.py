"""Tabular Q-learning with epsilon-greedy exploration (the release's ``qlearner`` agent)."""

from __future__ import annotations

import numpy as np

from rl_agent.agents.qtable import StateKey, TabularQAgent, state_key
from rl_common import EnvDescription, Experience
from rl_common.seeding import SeedLike


class QLearner(TabularQAgent):
    """One-step Q-learning on a table keyed by exact states.

    After each step ``Q(s, a) += alpha * (r + gamma * max_b Q(s', b) - Q(s, a))``; the step
    that ends an episode uses the terminal target: ``Q(s, a) += alpha * (r - Q(s, a))``.
    Actions are epsilon-greedy, greedy ties broken uniformly at random.

    Args:
        description: the environment's description.
        alpha: learning rate.
        gamma: discount factor.
        epsilon: probability of a uniformly random action.
        initialvalue: value of every action in a state seen for the first time.
        seed: seed of the agent's random stream.
    """

    name = "qlearner"

    def __init__(
        self,
        description: EnvDescription,
        *,
        alpha: float = 0.3,
        gamma: float = 0.99,
        epsilon: float = 0.1,
        initialvalue: float = 0.0,
        seed: SeedLike = None,
    ) -> None:
        super().__init__(
            description,
            alpha=alpha,
            gamma=gamma,
            epsilon=epsilon,
            initialvalue=initialvalue,
            seed=seed,
        )
        self._last: tuple[StateKey, int] | None = None

    def target(self, reward: float, next_key: StateKey | None) -> float:
        """Return ``reward + gamma * max Q(next)``, or ``reward`` if ``next_key`` is None."""
        if next_key is None:
            return float(reward)
        return float(reward) + self.gamma * float(self.q.row(next_key).max())

    def learn(self, key: StateKey, action: int, reward: float, next_key: StateKey | None) -> None:
        """Move ``Q(key, action)`` a step ``alpha`` toward the Q-learning target."""
        target = self.target(reward, next_key)
        row = self.q.row(key)
        row[action] += self.alpha * (target - row[action])

    def update(self, experience: Experience) -> None:
        """Apply the Q-learning update for one experience."""
        next_key = None if experience.terminal else state_key(experience.next_state)
        self.learn(state_key(experience.state), experience.action, experience.reward, next_key)

    def _act(self, state: np.ndarray) -> int:
        key, values = self.values(state)
        action = self.choose(values)
        self._last = (key, action)
        return action

    def _previous(self) -> tuple[StateKey, int]:
        if self._last is None:
            raise RuntimeError("call first_action before next_action or last_action")
        return self._last

    def first_action(self, state: np.ndarray) -> int:
        """Return an epsilon-greedy action for the start ``state``."""
        return self._act(state)

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Update the previous action's value, then return an epsilon-greedy action."""
        key, action = self._previous()
        self.learn(key, action, reward, state_key(state))
        return self._act(state)

    def last_action(self, reward: float) -> None:
        """Update the previous action's value toward the terminal target ``reward``."""
        key, action = self._previous()
        self.learn(key, action, reward, None)
        self._last = None

    def _restart(self) -> None:
        self._last = None
