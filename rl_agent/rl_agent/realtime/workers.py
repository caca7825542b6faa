"""Background threads that start and stop explicitly and never fail silently.

A :class:`Worker` runs one loop function in a daemon thread until its stop event is set.
An exception in the loop ends the thread and is kept: :meth:`Worker.check`, called by the
acting thread at every step, raises it there as a :class:`WorkerError` (so an agent stops
with the error instead of acting on a dead model or planner). :meth:`Worker.stop` sets the
event, wakes the loop and joins the thread.
"""

from __future__ import annotations

import threading
from collections.abc import Callable


class WorkerError(RuntimeError):
    """A background thread of a real-time agent failed; ``__cause__`` is its exception."""


class Worker:
    """One background thread running ``loop(stop)`` until ``stop`` is set.

    Args:
        name: the thread's name (shown in errors and by debuggers).
        loop: called once in the thread with the stop event; it must return soon after the
            event is set (wait on it, or on a condition :meth:`stop` notifies).
        wake: called by :meth:`stop` after setting the event, to wake a loop that waits on
            something else (a condition variable, say).
    """

    def __init__(
        self,
        name: str,
        loop: Callable[[threading.Event], None],
        wake: Callable[[], None] | None = None,
    ) -> None:
        self.name = name
        self.stopping = threading.Event()
        self._loop = loop
        self._wake = wake
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        """Start the thread (once)."""
        self._thread.start()

    def _run(self) -> None:
        try:
            self._loop(self.stopping)
        except BaseException as exc:  # noqa: BLE001 (kept and raised in the acting thread)
            self._error = exc
            self.stopping.set()

    @property
    def alive(self) -> bool:
        """True while the thread runs."""
        return self._thread.is_alive()

    def check(self) -> None:
        """Raise the thread's exception, if it had one.

        Raises:
            WorkerError: from the exception that ended the thread.
        """
        if self._error is not None:
            raise WorkerError(f"the {self.name} thread failed: {self._error!r}") from self._error

    def stop(self, timeout: float = 5.0) -> None:
        """Ask the loop to stop, wake it and join the thread (idempotent).

        Raises:
            RuntimeError: if the thread did not end within ``timeout`` seconds.
        """
        self.stopping.set()
        if self._wake is not None:
            self._wake()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise RuntimeError(f"the {self.name} thread did not stop within {timeout} s")
