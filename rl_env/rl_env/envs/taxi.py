"""Taxi (Dietterich 2000), as in the TEXPLORE release.

State ``[ns, ew, passenger, destination]`` on a 5x5 grid: ``passenger`` is the index of the
landmark where the passenger waits, or 4 while in the taxi; ``destination`` is a landmark
index 0-3. Actions: 0 north, 1 south, 2 east, 3 west, 4 pick up, 5 put down.
"""

from __future__ import annotations

import numpy as np

from rl_common import EnvDescription, Environment
from rl_common.seeding import SeedLike
from rl_env.envs.grid import Walls, perpendicular_slip

#: Landmark cells ``(ns, ew)``, indexed by the passenger and destination features.
LANDMARKS = ((4, 0), (0, 3), (4, 4), (0, 0))
IN_TAXI = len(LANDMARKS)
PICKUP, PUTDOWN = 4, 5

#: The release's map: walls east of column 0 and 2 in rows 0-1, east of column 1 in rows 3-4.
TAXI_WALLS = Walls(5, 5, east_of=[(0, 0), (1, 0), (0, 2), (1, 2), (3, 1), (4, 1)])


class Taxi(Environment):
    """The taxi task: fetch the passenger and drop them at their destination.

    Rewards: -1 per move (also into a wall) and per correct pick-up; -10 for a pick-up or
    put-down in the wrong place; +20 for the put-down at the destination, which ends the
    episode. Stochastic: a move goes as intended with probability 0.8, else to one of the
    two perpendicular directions; after a pick-up the first move that succeeds changes the
    destination to another landmark with probability 0.3 ("fickle passenger").

    Args:
        stochastic: noisy moves and the fickle passenger (the release's default).
        seed: seed of the one random stream (start states and noise).
    """

    def __init__(self, *, stochastic: bool = True, seed: SeedLike = None) -> None:
        super().__init__(
            EnvDescription(
                num_actions=6,
                min_state=np.zeros(4),
                max_state=np.array([4.0, 4.0, 4.0, 3.0]),
                max_reward=20.0,
                reward_range=30.0,
                episodic=True,
                stochastic=stochastic,
                title="Taxi" + ("" if stochastic else " (deterministic)"),
            ),
            seed=seed,
        )
        self.ns = self.ew = self.passenger = self.destination = 0
        self._fickle = False
        self.reset()

    def sensation(self) -> np.ndarray:
        """Return ``[ns, ew, passenger, destination]``."""
        return np.array([self.ns, self.ew, self.passenger, self.destination], dtype=np.float64)

    def terminal(self) -> bool:
        """Return True once the passenger has been put down at the destination."""
        return self.passenger == self.destination

    def reset(self) -> None:
        """Place taxi, passenger and a different destination uniformly at random."""
        self.ns = int(self.rng.integers(TAXI_WALLS.height))
        self.ew = int(self.rng.integers(TAXI_WALLS.width))
        self.passenger = int(self.rng.integers(len(LANDMARKS)))
        self.destination = int(self.rng.integers(len(LANDMARKS) - 1))
        if self.destination >= self.passenger:
            self.destination += 1
        self._fickle = False

    def _apply(self, action: int) -> float:
        here = (self.ns, self.ew)
        if action == PICKUP:
            if self.passenger != IN_TAXI and here == LANDMARKS[self.passenger]:
                self.passenger = IN_TAXI
                self._fickle = self.stochastic
                return -1.0
            return -10.0
        if action == PUTDOWN:
            if self.passenger == IN_TAXI and here == LANDMARKS[self.destination]:
                self.passenger = self.destination
                return 20.0
            return -10.0
        direction = perpendicular_slip(self.rng, action) if self.stochastic else action
        self.ns, self.ew = TAXI_WALLS.move(self.ns, self.ew, direction)
        if (self.ns, self.ew) != here and self._fickle:
            self._fickle = False
            if self.rng.random() < 0.3:
                shift = int(self.rng.integers(1, len(LANDMARKS)))
                self.destination = (self.destination + shift) % len(LANDMARKS)
        return -1.0
