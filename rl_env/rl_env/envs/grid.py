"""Walls and move noise of rectangular grid worlds, shared by Taxi and the room domains.

Coordinates are ``(ns, ew)``: ``ns`` grows northwards, ``ew`` eastwards. Directions are
0 = north, 1 = south, 2 = east, 3 = west, as the grid domains number their move actions.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

NORTH, SOUTH, EAST, WEST = 0, 1, 2, 3

#: Change of ``(ns, ew)`` for each direction.
MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1))


class Walls:
    """Which moves between neighbouring cells are blocked; the outer border always is.

    Args:
        height: number of rows (``ns`` in ``0 .. height - 1``).
        width: number of columns (``ew`` in ``0 .. width - 1``).
        east_of: cells ``(ns, ew)`` with a wall on their east side (between ``ew`` and
            ``ew + 1``).
        north_of: cells ``(ns, ew)`` with a wall on their north side (between ``ns`` and
            ``ns + 1``).
    """

    def __init__(
        self,
        height: int,
        width: int,
        east_of: Iterable[tuple[int, int]] = (),
        north_of: Iterable[tuple[int, int]] = (),
    ) -> None:
        self.height = height
        self.width = width
        self._east = np.zeros((height, width), dtype=bool)
        self._north = np.zeros((height, width), dtype=bool)
        self._east[:, width - 1] = True
        self._north[height - 1, :] = True
        for ns, ew in east_of:
            self._east[ns, ew] = True
        for ns, ew in north_of:
            self._north[ns, ew] = True

    def blocked(self, ns: int, ew: int, direction: int) -> bool:
        """Return True if moving from ``(ns, ew)`` in ``direction`` hits a wall or the border."""
        if direction == NORTH:
            return bool(self._north[ns, ew])
        if direction == SOUTH:
            return ns == 0 or bool(self._north[ns - 1, ew])
        if direction == EAST:
            return bool(self._east[ns, ew])
        return ew == 0 or bool(self._east[ns, ew - 1])

    def move(self, ns: int, ew: int, direction: int) -> tuple[int, int]:
        """Return the cell reached from ``(ns, ew)`` in ``direction`` (the same cell if blocked)."""
        if self.blocked(ns, ew, direction):
            return ns, ew
        dns, dew = MOVES[direction]
        return ns + dns, ew + dew


#: Probability that a noisy move goes in the intended direction.
P_INTENDED = 0.8


def slip(rng: np.random.Generator, intended: int, first: int, second: int) -> int:
    """Return ``intended`` with probability 0.8, else ``first`` or ``second`` (0.1 each)."""
    if rng.random() < P_INTENDED:
        return intended
    return first if rng.random() < 0.5 else second


def perpendicular_slip(rng: np.random.Generator, direction: int) -> int:
    """Return a compass move (0 N, 1 S, 2 E, 3 W) that slips sideways 10% each way."""
    if direction in (NORTH, SOUTH):
        return slip(rng, direction, EAST, WEST)
    return slip(rng, direction, NORTH, SOUTH)
