"""The uniformly random agent: a baseline, and the smoke test of the agent/env protocol."""

from __future__ import annotations

import numpy as np

from rl_common import Agent, EnvDescription
from rl_common.seeding import SeedLike, make_rng


class RandomAgent(Agent):
    """Picks every action uniformly at random and learns nothing.

    Args:
        description: the environment's description (only ``num_actions`` is used).
        seed: seed of the agent's random stream.
    """

    def __init__(self, description: EnvDescription, *, seed: SeedLike = None) -> None:
        self.num_actions = description.num_actions
        self.rng = make_rng(seed)

    def _draw(self) -> int:
        return int(self.rng.integers(self.num_actions))

    def first_action(self, state: np.ndarray) -> int:
        """Return a uniformly random action."""
        return self._draw()

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Return a uniformly random action."""
        return self._draw()

    def last_action(self, reward: float) -> None:
        """Do nothing: the random agent does not learn."""
