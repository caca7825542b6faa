"""A one-line progress bar on standard error, drawn only when that is a terminal."""

from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import TextIO

WIDTH = 30


class Progress:
    """Counts finished episodes and redraws a bar at most ten times a second.

    Args:
        total: episodes expected.
        stream: where to draw (default: standard error); nothing is drawn unless it is a
            terminal.
    """

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self.total = total
        self.done = 0
        self.start = time.monotonic()
        self.drawn_at = -1.0
        self.visible = False

    def advance(self, count: int = 1) -> None:
        """Count ``count`` more finished episodes."""
        self.done += count
        now = time.monotonic()
        if self.enabled and (now - self.drawn_at >= 0.1 or self.done >= self.total):
            self._draw(now)

    def echo(self, text: str) -> None:
        """Print ``text`` on standard output, above the bar."""
        self._clear()
        print(text, flush=True)

    def _draw(self, now: float) -> None:
        elapsed = now - self.start
        filled = WIDTH * self.done // max(self.total, 1)
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = f", {(self.total - self.done) / rate:.0f} s left" if rate else ""
        self.stream.write(
            f"\r[{'#' * filled}{'.' * (WIDTH - filled)}] {self.done}/{self.total} episodes, "
            f"{elapsed:.0f} s elapsed{eta}\033[K"
        )
        self.stream.flush()
        self.drawn_at, self.visible = now, True

    def _clear(self) -> None:
        if self.visible:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self.visible = False

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._clear()
