"""Tabular Q-learning with epsilon-greedy exploration (the release's ``qlearner`` agent)."""

from __future__ import annotations

import numpy as np

from rl_agent.agents.qtable import TabularQAgent, q_step, q_update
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

    def learn(self, sid: int, action: int, reward: float, nxt: int) -> None:
        """Move ``Q(sid, action)`` a step ``alpha`` toward the Q-learning target.

        ``nxt`` is the next state's row, or -1 at the end of the episode (target ``reward``).
        """
        q_update(self.q.values, sid, action, float(reward), nxt, self.alpha, self.gamma)

    def update(self, experience: Experience) -> None:
        """Apply the Q-learning update for one experience.

        Raises:
            ValueError: if a state is invalid or the action is out of range.
        """
        sid, action, nxt = self.experience_indices(experience)
        self.learn(sid, action, experience.reward, nxt)

    def _act(self, sid: int) -> int:
        action = self.choose(sid)
        self._last = (sid, action)
        return action

    def first_action(self, state: np.ndarray) -> int:
        """Return an epsilon-greedy action for the start ``state``."""
        return self._act(self.state_index(state))

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Update the previous action's value, then return an epsilon-greedy action."""
        prev, action = self._previous()
        sid = self.state_index(state)
        action = int(
            q_step(
                self.q.values, prev, action, float(reward), sid, self.alpha, self.gamma,
                self.epsilon, self.uniforms.draw(),
            )
        )
        self._last = (sid, action)
        return action

    def last_action(self, reward: float) -> None:
        """Update the previous action's value toward the terminal target ``reward``."""
        prev, action = self._previous()
        self.learn(prev, action, reward, -1)
        self._last = None
