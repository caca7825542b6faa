"""A wrapper that shows a tabular agent grid points instead of continuous states.

The release's discretizing agent: with ``nstates`` (or per-feature ``bins``) given, a
model-free agent such as Q-learning sees every state, and the states of its seed
experiences, snapped to the nearest point of the grid of :class:`Discretizer`, so its
table stays finite on continuous domains. Rewards pass through unchanged (the original
truncated them to integers).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rl_agent.planners.base import Discretizer
from rl_common import Agent, Experience


class Discretizing(Agent):
    """Runs ``agent`` on the grid points of ``discretizer``.

    Files saved by the wrapped agent hold grid-point states: load them (``savedpolicy``
    included) with the same grid.
    """

    def __init__(self, agent: Agent, discretizer: Discretizer) -> None:
        self.agent = agent
        self.discretizer = discretizer

    def _snap(self, state: np.ndarray) -> np.ndarray:
        return self.discretizer.snap(state)

    def first_action(self, state: np.ndarray) -> int:
        """Return the wrapped agent's action for the grid point of ``state``."""
        return self.agent.first_action(self._snap(state))

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Pass ``reward`` on and return the action for the grid point of ``state``."""
        return self.agent.next_action(reward, self._snap(state))

    def last_action(self, reward: float) -> None:
        """Pass the episode's last reward on."""
        self.agent.last_action(reward)

    def seed_with(self, experiences: Sequence[Experience]) -> None:
        """Give the wrapped agent the experiences with both states snapped to the grid."""
        self.agent.seed_with(
            [
                Experience(
                    self._snap(e.state), e.action, e.reward, self._snap(e.next_state), e.terminal
                )
                for e in experiences
            ]
        )

    def save(self, path: str | Path) -> None:
        """Save the wrapped agent's learned state (grid-point states)."""
        self.agent.save(path)

    def load(self, path: str | Path) -> None:
        """Load the wrapped agent's learned state."""
        self.agent.load(path)

    def close(self) -> None:
        """Close the wrapped agent."""
        self.agent.close()
