"""Helpers for tests that start ROS 2 nodes: an isolated ROS environment and node processes.

Tests import this module; the packages do not. It does not import rclpy itself. The
domain ids of the tests and of ``scripts/demo.sh`` come from one allocator (a lock file
per id under the temp dir, see :func:`claim_domain_id`); the demo runs
``python -m rl_common.testing --hold-domain-id PID``, which prints an id held until that
process ends.
"""

from __future__ import annotations

import argparse
import fcntl
import os
import re
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

#: Domain ids handed out: ROS 2's range for localhost discovery on Linux is 0-101, and 0 is
#: everyone's default.
DOMAIN_IDS = range(1, 102)
#: The lock this process holds on its domain id (kept open: closing it frees the id).
_claimed: tuple[int, IO[str]] | None = None


def lock_dir() -> Path:
    """Return the folder of the domain ids' lock files (in the temp dir, shared by all)."""
    return Path(tempfile.gettempdir()) / "ros_domain_ids"


def _try_lock(domain: int) -> IO[str] | None:
    """Return the open lock file of ``domain`` if this process could lock it, else None."""
    folder = lock_dir()
    try:
        folder.mkdir()
        folder.chmod(0o1777)  # shared by every user's runs, as the temp dir is
    except FileExistsError:
        pass
    try:
        handle = (folder / f"{domain}.lock").open("a")
    except OSError:  # another user's file
        return None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


def claim_domain_id() -> int:
    """Return a ROS_DOMAIN_ID in :data:`DOMAIN_IDS` that no other process on this machine holds.

    The id stays this process's until it ends (an exclusive lock on its file under
    :func:`lock_dir`, released by the kernel however the process ends); a second call
    returns the same id. Runs that do not use this allocator are not seen.

    Raises:
        RuntimeError: if every id is held.
    """
    global _claimed
    if _claimed is not None:
        return _claimed[0]
    start = os.getpid() % len(DOMAIN_IDS)
    for i in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[(start + i) % len(DOMAIN_IDS)]
        handle = _try_lock(domain)
        if handle is not None:
            _claimed = (domain, handle)
            return domain
    raise RuntimeError(
        f"no free ROS_DOMAIN_ID: processes hold every id of {DOMAIN_IDS.start}-"
        f"{DOMAIN_IDS.stop - 1} (lock files in {lock_dir()})"
    )


def hold_domain_id(pid: int) -> int:
    """Claim a domain id for process ``pid`` and return it; it is held until ``pid`` ends.

    A forked child, in a session of its own (a Ctrl-C in the terminal does not end it), with
    no standard streams, keeps the lock and exits when ``pid`` has ended.

    Raises:
        RuntimeError: if every id is held.
        ProcessLookupError: if there is no process ``pid``.
    """
    watched = os.pidfd_open(pid)
    domain = claim_domain_id()
    if os.fork():
        return domain
    os.setsid()
    devnull = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(devnull, fd)
    select.select([watched], [], [])  # readable once the process has ended
    os._exit(0)


def isolate_ros(environ: dict[str, str] | None = None) -> int:
    """Give this test process its own ROS_DOMAIN_ID and keep discovery on localhost.

    The id comes from :func:`claim_domain_id`: no other test or demo on this machine has it
    while this process runs.

    Returns:
        The domain id written to ``environ`` (``os.environ`` by default).
    """
    environ = os.environ if environ is None else environ
    domain = claim_domain_id()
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


def main(argv: Sequence[str] | None = None) -> int:
    """Print a domain id held for ``--hold-domain-id PID`` (scripts/demo.sh); exit code."""
    parser = argparse.ArgumentParser(
        prog="python -m rl_common.testing",
        description="Print a ROS_DOMAIN_ID that no test or demo on this machine holds, held "
        "until process PID ends.",
    )
    parser.add_argument("--hold-domain-id", type=int, required=True, metavar="PID")
    args = parser.parse_args(argv)
    try:
        print(hold_domain_id(args.hold_domain_id))
    except (RuntimeError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
