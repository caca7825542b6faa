"""Four Rooms (Sutton, Precup and Singh 1999), as in the TEXPLORE release.

State ``[ns, ew]`` on an 11x11 grid split into four rooms by one-cell-thick walls: column 5
(doorways at rows 1 and 8), row 5 west of the middle wall (doorway at column 1) and row 4
east of it (doorway at column 8). Episodes start in the north-west room (rows 6-10,
columns 0-4) and end at the goal ``(1, 10)`` in the south-east room. Actions: 0 north,
1 south, 2 east, 3 west.

This module also holds :class:`RoomWorld`, the base class of Four Rooms, Energy Rooms and
Two Rooms.
"""

from __future__ import annotations

import numpy as np

from rl_common import EnvDescription, Environment
from rl_common.seeding import SeedLike
from rl_env.envs.grid import Walls, perpendicular_slip


def _four_rooms_walls() -> Walls:
    east_of = [(ns, ew) for ns in range(11) if ns not in (1, 8) for ew in (4, 5)]
    east_of += [(5, 0), (5, 1), (4, 7), (4, 8)]  # sides of the two north-south doorways
    north_of = [(0, 5), (1, 5), (7, 5), (8, 5)]  # above and below the east-west doorways
    north_of += [(ns, ew) for ew in (0, 2, 3, 4, 5) for ns in (4, 5)]  # west wall, row 5
    north_of += [(ns, ew) for ew in (5, 6, 7, 9, 10) for ns in (3, 4)]  # east wall, row 4
    return Walls(11, 11, east_of=east_of, north_of=north_of)


#: The release's four-room map (the wall cells themselves cannot be entered).
FOUR_ROOMS_WALLS = _four_rooms_walls()
FOUR_ROOMS_GOAL = (1, 10)
#: Inclusive ``(first, last)`` rows and columns of the start region (the north-west room).
FOUR_ROOMS_START = ((6, 10), (0, 4))


class RoomWorld(Environment):
    """A grid of rooms with one goal cell and noisy compass moves (actions 0 N, 1 S, 2 E, 3 W).

    Subclasses give the map, the goal and the start region, and call :meth:`reset` at the
    end of their ``__init__``.

    Args:
        description: what the agent is told about the domain.
        walls: the map.
        goal: the goal cell ``(ns, ew)``; reaching it ends the episode.
        start: inclusive ``((first_ns, last_ns), (first_ew, last_ew))`` of the start cells.
        seed: seed of the one random stream.
    """

    def __init__(
        self,
        description: EnvDescription,
        walls: Walls,
        goal: tuple[int, int],
        start: tuple[tuple[int, int], tuple[int, int]],
        *,
        seed: SeedLike = None,
    ) -> None:
        super().__init__(description, seed=seed)
        self.walls = walls
        self.goal = goal
        self.start = start
        self.ns = self.ew = 0

    def sensation(self) -> np.ndarray:
        """Return ``[ns, ew]``."""
        return np.array([self.ns, self.ew], dtype=np.float64)

    def terminal(self) -> bool:
        """Return True at the goal cell."""
        return (self.ns, self.ew) == self.goal

    def reset(self) -> None:
        """Move to a uniformly random cell of the start region."""
        (ns_lo, ns_hi), (ew_lo, ew_hi) = self.start
        self.ns = int(self.rng.integers(ns_lo, ns_hi + 1))
        self.ew = int(self.rng.integers(ew_lo, ew_hi + 1))

    def _move(self, direction: int) -> None:
        """Move one cell towards ``direction`` (perturbed if stochastic), unless blocked."""
        if self.stochastic:
            direction = perpendicular_slip(self.rng, direction)
        self.ns, self.ew = self.walls.move(self.ns, self.ew, direction)

    def _step_reward(self) -> float:
        """Return the release's -1 per step, 0 for the step that reaches the goal."""
        return 0.0 if self.terminal() else -1.0


class FourRooms(RoomWorld):
    """The four-room navigation task.

    Rewards: -1 per step (also into a wall), 0 for the step that reaches the goal, which ends
    the episode. Stochastic: a move goes as intended with probability 0.8, else to one of the
    two perpendicular directions (0.1 each). Start cells are random in both versions.

    Args:
        stochastic: noisy moves (the release's default).
        seed: seed of the one random stream (start states and noise).
    """

    def __init__(self, *, stochastic: bool = True, seed: SeedLike = None) -> None:
        super().__init__(
            self._describe(stochastic),
            FOUR_ROOMS_WALLS,
            FOUR_ROOMS_GOAL,
            FOUR_ROOMS_START,
            seed=seed,
        )
        self.reset()

    @staticmethod
    def _describe(stochastic: bool) -> EnvDescription:
        return EnvDescription(
            num_actions=4,
            min_state=np.zeros(2),
            max_state=np.full(2, 10.0),
            max_reward=0.0,
            reward_range=1.0,
            episodic=True,
            stochastic=stochastic,
            title="Four Rooms" + ("" if stochastic else " (deterministic)"),
        )

    def _apply(self, action: int) -> float:
        self._move(action)
        return self._step_reward()
