"""Helpers for tests that start ROS 2 nodes: an isolated ROS environment and node processes.

Tests import this module; the packages do not. It does not import rclpy itself.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType


def isolate_ros(environ: dict[str, str] | None = None) -> int:
    """Give this test process its own ROS_DOMAIN_ID (1-100) and keep discovery on localhost.

    Returns:
        The domain id written to ``environ`` (``os.environ`` by default).
    """
    environ = os.environ if environ is None else environ
    domain = 1 + os.getpid() % 100
    environ["ROS_DOMAIN_ID"] = str(domain)
    environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    environ.setdefault("ROS_LOG_DIR", str(Path(os.environ.get("TMPDIR", "/tmp")) / "ros_log"))
    return domain


def executable(package: str, name: str) -> str:
    """Return the path of the console script ``name`` installed by ``package``.

    Raises:
        FileNotFoundError: if the package is not on AMENT_PREFIX_PATH or lacks the script.
    """
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        path = Path(prefix) / "lib" / package / name
        if prefix and path.is_file():
            return str(path)
    raise FileNotFoundError(f"no executable {name!r} of package {package!r} on AMENT_PREFIX_PATH")


class NodeProcess:
    """A node in its own OS process, whose output lines are collected as they come.

    Use as a context manager: leaving the block stops the process (SIGINT, then SIGKILL
    after ``stop_timeout`` seconds), so no node outlives its test.

    Args:
        command: the executable and its arguments.
        env: extra environment variables.
        stop_timeout: seconds to wait after SIGINT before killing.
    """

    def __init__(
        self,
        command: Sequence[str],
        env: Mapping[str, str] | None = None,
        stop_timeout: float = 5.0,
    ) -> None:
        full_env = dict(os.environ)
        full_env.update({"PYTHONUNBUFFERED": "1", "RCUTILS_LOGGING_BUFFERED_STREAM": "0"})
        full_env.update(env or {})
        self.stop_timeout = stop_timeout
        self._lines: list[str] = []
        self._cond = threading.Condition()
        self.proc = subprocess.Popen(
            list(command),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=full_env,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._cond:
                self._lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def output(self) -> str:
        """Everything the process printed so far, one line per line."""
        with self._cond:
            return "\n".join(self._lines)

    def wait_for(self, pattern: str, timeout: float = 20.0, count: int = 1) -> list[str]:
        """Wait until ``count`` output lines match the regex ``pattern``; return them.

        Raises:
            TimeoutError: if they do not appear within ``timeout`` seconds (or the process
                ends first); the message holds the output.
        """
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                hits = [line for line in self._lines if regex.search(line)]
                if len(hits) >= count:
                    return hits[:count]
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    raise TimeoutError(
                        f"{count} line(s) matching {pattern!r} not seen; output:\n"
                        + "\n".join(self._lines)
                    )
                self._cond.wait(min(remaining, 0.2))

    def wait(self, timeout: float = 20.0) -> int:
        """Wait for the process to end by itself; return its exit code.

        Raises:
            subprocess.TimeoutExpired: if it is still running after ``timeout`` seconds.
        """
        code = self.proc.wait(timeout)
        self._reader.join(timeout=2)
        return code

    def stop(self) -> int:
        """Stop the process (SIGINT, then SIGKILL) and return its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(self.stop_timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(timeout=2)
        return self.proc.returncode

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
