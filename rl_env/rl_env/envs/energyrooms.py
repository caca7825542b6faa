"""Energy Rooms: Four Rooms with an energy level that stations refill, as in the TEXPLORE release.

State ``[ns, ew, energy]``: the Four Rooms map, start region and goal ``(1, 10)``
(:mod:`rl_env.envs.fourrooms`), plus ``energy`` in 0-10. Every step uses one unit of energy
(never below 0); a step taken from one of the four stations ``(7, 3)``, ``(7, 7)``,
``(3, 3)``, ``(3, 7)`` (one in each room) first refills it to 10. Actions: 0 north, 1 south,
2 east, 3 west.
"""

from __future__ import annotations

import numpy as np

from rl_common import EnvDescription
from rl_common.seeding import SeedLike
from rl_env.envs.fourrooms import FourRooms
from rl_env.envs.grid import P_INTENDED

#: Cells ``(ns, ew)`` whose station refills the energy, one per room.
STATIONS = frozenset({(7, 3), (7, 7), (3, 3), (3, 7)})
#: Energy at the start of an episode and after a refill.
FULL_ENERGY = 10


class EnergyRooms(FourRooms):
    """The four-room task with an energy level to manage.

    Each step first spends one unit of energy (stochastic: only with probability 0.8), then
    refills it to 10 if the step starts on a station, then moves. Rewards: 0 for the step that
    reaches the goal (ending the episode), -2 for any other step that leaves the energy at 0,
    -1 otherwise. Moves are noisy as in Four Rooms (0.8 intended, 0.1 each perpendicular
    direction) when stochastic. Episodes start with full energy on a random cell of the
    north-west room.

    Args:
        stochastic: noisy moves and energy use (the release's default).
        seed: seed of the one random stream (start states and noise).
    """

    def __init__(self, *, stochastic: bool = True, seed: SeedLike = None) -> None:
        self.energy = FULL_ENERGY
        super().__init__(stochastic=stochastic, seed=seed)

    @staticmethod
    def _describe(stochastic: bool) -> EnvDescription:
        return EnvDescription(
            num_actions=4,
            min_state=np.zeros(3),
            max_state=np.array([10.0, 10.0, float(FULL_ENERGY)]),
            max_reward=0.0,
            reward_range=2.0,
            episodic=True,
            stochastic=stochastic,
            title="Energy Rooms" + ("" if stochastic else " (deterministic)"),
        )

    def sensation(self) -> np.ndarray:
        """Return ``[ns, ew, energy]``."""
        return np.array([self.ns, self.ew, self.energy], dtype=np.float64)

    def reset(self) -> None:
        """Move to a random cell of the north-west room with full energy."""
        super().reset()
        self.energy = FULL_ENERGY

    def _apply(self, action: int) -> float:
        if not self.stochastic or self.rng.random() < P_INTENDED:
            self.energy -= 1
        if (self.ns, self.ew) in STATIONS:
            self.energy = FULL_ENERGY
        self.energy = max(self.energy, 0)
        self._move(action)
        if self.terminal():
            return 0.0
        return -2.0 if self.energy == 0 else -1.0
