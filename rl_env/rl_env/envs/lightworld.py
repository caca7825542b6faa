"""Light World (Konidaris and Barto 2007), as in the TEXPLORE release.

A chain of four rooms, entered one after the other (room 3 leads back to room 0). In each
room the agent picks up a key, presses the lock to open the door and walks out through the
door. State (17 features)::

    [ns, ew, have_key, door_open, room,
     key_n, key_e, key_w, key_s, lock_n, lock_e, lock_w, lock_s,
     door_n, door_e, door_w, door_s]

``ns`` grows northwards and ``ew`` eastwards inside the current room. Each "light" sensor
reads ``10 - d`` when its object lies ``d >= 0`` cells away along that direction's axis
(north: the object's ``ns`` is at least the agent's, and so on), else 0; the key's sensors
are dark once the key is held and the door's until it is open. Actions: 0 north, 1 east,
2 west, 3 south, 4 pick up, 5 press.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rl_common import EnvDescription, Environment
from rl_common.seeding import SeedLike

NORTH, EAST, WEST, SOUTH, PICKUP, PRESS = range(6)
#: Change of ``(ns, ew)`` for each move action.
MOVES = {NORTH: (1, 0), EAST: (0, 1), WEST: (0, -1), SOUTH: (-1, 0)}
#: The two directions a move can slip to.
PERPENDICULAR = {NORTH: (EAST, WEST), SOUTH: (EAST, WEST), EAST: (NORTH, SOUTH),
                 WEST: (NORTH, SOUTH)}
MAX_SENSE = 10
EXIT_REWARD = 10.0
SUCCESS = 0.9


@dataclass(frozen=True)
class Room:
    """One room: a ``height`` x ``width`` grid whose outermost cells are walls.

    The lock and the door are wall cells the agent can step into from the inside; ``entry``
    is the wall cell where the agent arrives from the previous room. A room without a key
    (``has_key`` False) counts as if the key were already held.
    """

    height: int
    width: int
    lock: tuple[int, int]
    door: tuple[int, int]
    entry: tuple[int, int]
    has_key: bool = True

    def interior(self, ns: int, ew: int) -> bool:
        """Return True if ``(ns, ew)`` is inside the walls."""
        return 0 < ns < self.height - 1 and 0 < ew < self.width - 1

    def exit_direction(self) -> int:
        """Return the move that leaves the room through the (open) door."""
        ns, ew = self.door
        if ns == self.height - 1:
            return NORTH
        if ns == 0:
            return SOUTH
        return EAST if ew == self.width - 1 else WEST


#: The release's four rooms; each door's wall side matches the next room's entry cell.
ROOMS = (
    Room(8, 7, lock=(2, 6), door=(5, 6), entry=(0, 2)),
    Room(6, 5, lock=(0, 3), door=(0, 1), entry=(3, 0)),
    Room(8, 5, lock=(3, 4), door=(3, 0), entry=(7, 1), has_key=False),
    Room(6, 7, lock=(0, 4), door=(5, 2), entry=(3, 6)),
)


class LightWorld(Environment):
    """Open the door of each room in turn and walk through it; never terminal.

    A move goes one cell unless it would enter a wall that is not the lock or the door;
    moves along a wall the agent stands in are blocked. Pick up takes the key when on its
    cell; press opens the door when on the lock with the key. Moving outwards from the open
    door enters the next room at its entry cell (the key then lies on a uniformly random
    inside cell, also at the start). Rewards: +10 for leaving a room, else 0. Stochastic: a
    move goes as intended with probability 0.9, else to one of the two perpendicular
    directions; pick up and press do nothing with probability 0.1. The start cell is
    uniformly random inside room 0; it and the key cells stay random when deterministic,
    as in the release.

    Args:
        stochastic: noisy actions (the release's default).
        seed: seed of the one random stream (start cell, key cells and noise).
    """

    def __init__(self, *, stochastic: bool = True, seed: SeedLike = None) -> None:
        max_state = np.full(17, float(MAX_SENSE))
        max_state[:5] = [8.0, 8.0, 1.0, 1.0, len(ROOMS) - 1]
        super().__init__(
            EnvDescription(
                num_actions=6,
                min_state=np.zeros(17),
                max_state=max_state,
                max_reward=EXIT_REWARD,
                reward_range=EXIT_REWARD,
                episodic=False,
                stochastic=stochastic,
                title="Light World" + ("" if stochastic else " (deterministic)"),
            ),
            seed=seed,
        )
        self.room = self.ns = self.ew = 0
        self.key = (0, 0)
        self.have_key = self.door_open = False
        self.reset()

    def sensation(self) -> np.ndarray:
        """Return the 17 features listed in the module docstring."""
        room = ROOMS[self.room]
        objects = (
            (self.key, not self.have_key),
            (room.lock, True),
            (room.door, self.door_open),
        )
        lights = []
        for (ns, ew), lit in objects:
            lights += [
                MAX_SENSE - (ns - self.ns) if lit and ns >= self.ns else 0,
                MAX_SENSE - (ew - self.ew) if lit and ew >= self.ew else 0,
                MAX_SENSE - (self.ew - ew) if lit and ew <= self.ew else 0,
                MAX_SENSE - (self.ns - ns) if lit and ns <= self.ns else 0,
            ]
        return np.array(
            [self.ns, self.ew, self.have_key, self.door_open, self.room, *lights],
            dtype=np.float64,
        )

    def terminal(self) -> bool:
        """Return False: the task goes on forever."""
        return False

    def reset(self) -> None:
        """Go back to room 0, at a uniformly random inside cell, without key or open door."""
        room = ROOMS[0]
        self.room = 0
        self.ns = int(self.rng.integers(1, room.height - 1))
        self.ew = int(self.rng.integers(1, room.width - 1))
        self._enter_room()

    def _enter_room(self) -> None:
        room = ROOMS[self.room]
        self.have_key = not room.has_key
        self.door_open = False
        self.key = (-1, -1)
        if room.has_key:
            self.key = (
                int(self.rng.integers(1, room.height - 1)),
                int(self.rng.integers(1, room.width - 1)),
            )

    def _apply(self, action: int) -> float:
        if self.stochastic:
            action = self._noisy(action)
        room = ROOMS[self.room]
        here = (self.ns, self.ew)
        if action in MOVES:
            dns, dew = MOVES[action]
            target = (self.ns + dns, self.ew + dew)
            if dns:  # north or south: blocked while standing in the east or west wall
                free = 0 < self.ew < room.width - 1
            else:  # east or west: blocked while standing in the north or south wall
                free = 0 < self.ns < room.height - 1
            if free and (room.interior(*target) or target in (room.lock, room.door)):
                self.ns, self.ew = target
            elif self.door_open and here == room.door and action == room.exit_direction():
                self.room = (self.room + 1) % len(ROOMS)
                self.ns, self.ew = ROOMS[self.room].entry
                self._enter_room()
                return EXIT_REWARD
        elif action == PICKUP and here == self.key:
            self.have_key = True
        elif action == PRESS and here == room.lock and self.have_key:
            self.door_open = True
        return 0.0

    def _noisy(self, action: int) -> int:
        """Return the action that actually happens, or -1 for a failed pick-up or press."""
        if self.rng.random() < SUCCESS:
            return action
        if action in PERPENDICULAR:
            return PERPENDICULAR[action][int(self.rng.random() < 0.5)]
        return -1
