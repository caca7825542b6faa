"""A delay line: what Mountain Car's observations and Two Rooms' actions go through."""

from __future__ import annotations

from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class DelayLine(Generic[T]):
    """A fixed-length queue that hands back each value ``delay`` pushes after it went in.

    With ``delay == 0`` every value comes straight back out.

    Args:
        delay: number of steps (>= 0) between a value going in and coming out.
    """

    def __init__(self, delay: int) -> None:
        if delay < 0:
            raise ValueError(f"delay must be >= 0, got {delay}")
        self.delay = delay
        self._queue: deque[T] = deque(maxlen=delay + 1)

    def fill(self, value: T) -> None:
        """Forget the past: the next ``delay`` outputs are ``value``."""
        self._queue.clear()
        self._queue.extend([value] * (self.delay + 1))

    def push(self, value: T) -> T:
        """Add the newest value and return the one from ``delay`` pushes ago."""
        self._queue.append(value)
        return self._queue[0]

    @property
    def pending(self) -> tuple[T, ...]:
        """The values pushed since ``oldest``, oldest first (``delay`` of them)."""
        return tuple(self._queue)[1:]

    @property
    def oldest(self) -> T:
        """The value pushed ``delay`` pushes ago (the last one ``push`` returned)."""
        return self._queue[0]
