"""An agent that acts greedily on a saved Q table (the release's ``savedpolicy`` agent)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rl_agent.agents.qtable import argmax_random, load_qtable, save_qtable, state_key
from rl_common import Agent, EnvDescription
from rl_common.seeding import SeedLike, make_rng


class SavedPolicy(Agent):
    """Acts greedily on the Q table in ``filename``, written by any tabular agent's ``save``.

    Ties, and states absent from the table, get a uniformly random action. The agent does
    not learn: rewards and seed experiences are ignored.

    Args:
        description: the environment's description.
        filename: the Q-table ``.npz`` file to load (required).
        seed: seed of the random tie-break stream.

    Raises:
        ValueError: if ``filename`` is empty, the file is malformed or its sizes differ
            from the environment's.
        FileNotFoundError: if there is no file at ``filename``.
    """

    name = "savedpolicy"

    def __init__(
        self, description: EnvDescription, *, filename: str = "", seed: SeedLike = None
    ) -> None:
        if not filename:
            raise ValueError("the savedpolicy agent needs a filename: the Q table to act on")
        self.description = description
        self.num_actions = description.num_actions
        self.rng = make_rng(seed)
        self.header: dict[str, Any] = {}
        self.load(filename)

    def _act(self, state: np.ndarray) -> int:
        values = self.q.peek(state_key(state))
        if values is None:
            return int(self.rng.integers(self.num_actions))
        return argmax_random(values, self.rng)

    def first_action(self, state: np.ndarray) -> int:
        """Return a greedy action for ``state``."""
        return self._act(state)

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Return a greedy action for ``state`` (the reward is ignored)."""
        return self._act(state)

    def last_action(self, reward: float) -> None:
        """Do nothing: the policy is fixed."""

    def save(self, path: str | Path) -> None:
        """Write the loaded Q table to ``path``, keeping the saving agent's header."""
        save_qtable(
            path,
            self.q,
            agent=str(self.header.get("agent", self.name)),
            num_features=self.description.num_states,
            options=self.header.get("options", {}),
        )

    def load(self, path: str | Path) -> None:
        """Replace the policy with the Q table saved at ``path``.

        Raises:
            FileNotFoundError: if there is no file at ``path``.
            ValueError: if the file is malformed or its sizes differ from the environment's.
        """
        self.q, self.header, _ = load_qtable(
            path, num_actions=self.num_actions, num_features=self.description.num_states
        )
