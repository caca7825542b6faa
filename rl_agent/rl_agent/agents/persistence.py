"""A save directory for an agent that must survive a crash: experience log plus snapshots.

The directory holds four kinds of file:

- ``run.json``: the agent's name, options (its seed included) and the environment's
  description, written once. Reopening the directory with anything else is refused.
- ``experiences.log``: every experience the agent learned from (the environment's seeds
  and each step, with the past actions before it for an agent with a history of k
  actions), appended as it happens and flushed and fsync'd per record, so that a
  ``kill -9`` loses at most the record being written. A record that is cut short or fails
  its CRC-32 (the crash's) is dropped when the log is opened.
- ``agent-K.npz``: the learned state (:meth:`rl_common.Agent.save`) after the first K
  records of the log, replaced atomically (write, fsync, rename) by each save.
- ``episodes.json``: ``{"episodes": N}``, the number of the run's last ended episode,
  replaced atomically at each episode's end (a resumed run numbers its episodes on).

:meth:`SaveDirectory.restore` rebuilds a fresh agent of the same options: it loads the
newest snapshot, if the agent can save and load, and replays the records after it with
:meth:`rl_common.Agent.replay`; without a snapshot it replays the whole log.

Record layout (little endian): flags ``u1`` (bit 0 terminal, bit 1 seed), action ``i4``,
reward ``f8``, state ``f8 x n``, next state ``f8 x n``, history ``i4 x k`` (oldest first,
-1 where it is shorter), then ``u4`` CRC-32 of the bytes before it; the file starts with
the 8-byte magic ``TXPLOG02``, ``u4`` n and ``u4`` k. A ``TXPLOG01`` log (8-byte magic and
n, records without a history) is read as one of k = 0.
"""

from __future__ import annotations

import json
import os
import re
import struct
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from rl_common import Agent, EnvDescription, Experience

#: The ``format`` and ``version`` of ``run.json``.
FORMAT, VERSION = "texplore-save-directory", 1
MAGIC, MAGIC_V1 = b"TXPLOG02", b"TXPLOG01"
_HEAD = struct.Struct("<8sII")
_HEAD_V1 = struct.Struct("<8sI")
_CRC = struct.Struct("<I")
TERMINAL, SEED = 1, 2
_SNAPSHOT = re.compile(r"agent-(\d+)\.npz")
EPISODES = "episodes.json"


def describe_run(name: str, options: Mapping[str, Any], description: EnvDescription) -> dict:
    """Return the JSON-ready identity of a run: agent name, options, environment."""
    d = description
    return {
        "format": FORMAT,
        "version": VERSION,
        "agent": name,
        "options": dict(sorted(options.items())),
        "environment": {
            "title": d.title,
            "num_actions": d.num_actions,
            "min_state": d.min_state.tolist(),
            "max_state": d.max_state.tolist(),
            "max_reward": d.max_reward,
            "reward_range": d.reward_range,
            "episodic": d.episodic,
            "stochastic": d.stochastic,
        },
    }


def _differences(
    saved: Mapping[str, Any], wanted: Mapping[str, Any], prefix: str = ""
) -> list[str]:
    """Return ``key: saved -> wanted`` for every leaf that differs between the two."""
    out = []
    for key in sorted(set(saved) | set(wanted)):
        a, b = saved.get(key), wanted.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} -> {b!r}")
    return out


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomically(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


class Record(NamedTuple):
    """One experience of the log.

    Attributes:
        experience: the experience.
        seed: True for the environment's seed experiences.
        history: the past actions before it, oldest first (at most k).
    """

    experience: Experience
    seed: bool
    history: tuple[int, ...]


class Restored(NamedTuple):
    """What :meth:`SaveDirectory.restore` gave the agent.

    Attributes:
        snapshot: the number of log records the loaded snapshot covered (0 when none
            was loaded).
        replayed: records replayed after it.
        seeds: the seed experiences of the log, in order.
    """

    snapshot: int
    replayed: int
    seeds: list[Experience]


class SaveDirectory:
    """The save directory of one run; open it when the agent is built.

    Args:
        path: the directory (created if missing).
        name: the agent's registry name.
        options: the agent's options, its seed included (JSON-ready scalars).
        description: the environment the agent acts in.
        history: past actions the agent learns each experience with (k; 0: none).

    Raises:
        ValueError: if the directory belongs to another run (the message lists what
            differs), or its files are not such files (or a log of another k).
        OSError: if the directory cannot be created or written.
    """

    def __init__(
        self,
        path: str | Path,
        name: str,
        options: Mapping[str, Any],
        description: EnvDescription,
        history: int = 0,
    ) -> None:
        self.path = Path(path)
        self.history = int(history)
        self.path.mkdir(parents=True, exist_ok=True)
        self.num_features = description.num_states
        self.num_actions = description.num_actions
        run = describe_run(name, options, description)
        meta = self.path / "run.json"
        if meta.exists():
            try:
                saved = json.loads(meta.read_text())
            except json.JSONDecodeError as exc:
                raise ValueError(f"{str(meta)!r} is not JSON: {exc}") from None
            ok = isinstance(saved, dict)
            diff = _differences(saved, json.loads(json.dumps(run))) if ok else []
            if not ok or diff:
                raise ValueError(
                    f"save_path {str(self.path)!r} holds another run ("
                    + ("; ".join(diff) if diff else "not a run.json object")
                    + "): use another save_path or delete it"
                )
        else:
            _write_atomically(meta, json.dumps(run, indent=1).encode())
        n, k = self.num_features, self.history
        self._record = struct.Struct(f"<Bid{n}d{n}d{k}i")
        #: the log's records (:class:`Record`) when it was opened, until
        #: :meth:`restore` replays and releases them (appended records are not kept).
        self.records = self._read_log()
        #: the number of the run's last ended episode (0: none yet).
        self.episodes = self._read_episodes()
        #: records in the log (opened with, plus appended).
        self.count = len(self.records)
        self._log = open(self.path / "experiences.log", "ab")  # noqa: SIM115 (kept open)
        if self._log.tell() == 0:
            self._write(_HEAD.pack(MAGIC, self.num_features, self.history))

    def _read_log(self) -> list[Record]:
        """Return the log's valid records; cut a torn tail off."""
        log = self.path / "experiences.log"
        if not log.exists():
            return []
        data = log.read_bytes()
        n, k = self.num_features, self.history
        if data[:8] == MAGIC_V1 and len(data) >= _HEAD_V1.size and k == 0:
            head, (_, features), history = _HEAD_V1.size, _HEAD_V1.unpack_from(data), 0
        elif len(data) >= _HEAD.size and data[:8] == MAGIC:
            head, (_, features, history) = _HEAD.size, _HEAD.unpack_from(data)
        elif len(data) < _HEAD.size and MAGIC.startswith(data[:8]):
            log.write_bytes(b"")  # crashed while writing the header
            return []
        else:
            raise ValueError(f"{str(log)!r} is not an experience log")
        if features != n or history != k:
            raise ValueError(
                f"{str(log)!r} is a log of {features} features and a history of {history} "
                f"actions; this agent needs {n} and {k}"
            )
        size = self._record.size + _CRC.size
        records, offset = [], head
        while offset + size <= len(data):
            body = data[offset : offset + self._record.size]
            (crc,) = _CRC.unpack_from(data, offset + self._record.size)
            if zlib.crc32(body) != crc:
                break
            flags, action, reward, *values = self._record.unpack(body)
            experience = Experience(np.array(values[:n]), action, reward,
                                    np.array(values[n : 2 * n]), bool(flags & TERMINAL))
            past = tuple(a for a in values[2 * n :] if a >= 0)
            records.append(Record(experience, bool(flags & SEED), past))
            offset += size
        if offset != len(data):
            with open(log, "r+b") as handle:
                handle.truncate(offset)
                os.fsync(handle.fileno())
        return records

    def _read_episodes(self) -> int:
        """Return the number in ``episodes.json`` (0 without the file)."""
        path = self.path / EPISODES
        if not path.exists():
            return 0
        try:
            episodes = json.loads(path.read_text()).get("episodes")
        except (ValueError, AttributeError):  # not JSON or not UTF-8; not an object
            episodes = None
        if type(episodes) is not int or episodes < 0:
            raise ValueError(f"{str(path)!r} is not an episode count")
        return episodes

    def end_episode(self, number: int) -> None:
        """Record that the run's episode ``number`` ended, on disk when this returns."""
        self.episodes = int(number)
        _write_atomically(self.path / EPISODES, json.dumps({"episodes": self.episodes}).encode())

    def _write(self, data: bytes) -> None:
        self._log.write(data)
        self._log.flush()
        os.fsync(self._log.fileno())

    def append(
        self, experience: Experience, seed: bool = False, history: Sequence[int] = ()
    ) -> None:
        """Append ``experience`` (a seed, if ``seed``) to the log, on disk when this returns.

        ``history`` is the past actions before it, oldest first (the last k are kept).

        Raises:
            ValueError: if its sizes or actions do not fit the environment.
        """
        e = experience
        past = [int(a) for a in history][-self.history :] if self.history else []
        if any(not 0 <= a < self.num_actions for a in past):
            raise ValueError(f"a history action is out of range [0, {self.num_actions})")
        if e.state.size != self.num_features or e.next_state.size != self.num_features:
            raise ValueError(f"an experience needs {self.num_features} features per state")
        if not 0 <= e.action < self.num_actions:
            raise ValueError(f"action {e.action} is out of range [0, {self.num_actions})")
        flags = (TERMINAL if e.terminal else 0) | (SEED if seed else 0)
        padded = past + [-1] * (self.history - len(past))
        body = self._record.pack(flags, e.action, e.reward, *e.state, *e.next_state, *padded)
        self._write(body + _CRC.pack(zlib.crc32(body)))
        self.count += 1

    def snapshots(self) -> list[tuple[int, Path]]:
        """Return ``(records covered, file)`` of every snapshot, newest last."""
        found = []
        for path in self.path.iterdir():
            match = _SNAPSHOT.fullmatch(path.name)
            if match:
                found.append((int(match.group(1)), path))
        return sorted(found)

    def save(self, agent: Agent) -> bool:
        """Write ``agent``'s learned state as the snapshot of the log so far.

        Returns:
            True if written, False if the agent has no learned state to save.
        """
        count = self.count
        target = self.path / f"agent-{count}.npz"
        tmp = self.path / f"agent-{count}.npz.tmp"
        try:
            agent.save(tmp)
        except NotImplementedError:
            return False
        with open(tmp, "rb") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, target)
        _fsync_dir(self.path)
        for covered, path in self.snapshots():
            if covered != count:
                path.unlink()
        return True

    def restore(self, agent: Agent) -> Restored:
        """Bring the fresh ``agent`` to where the log ends: snapshot, then the records after it.

        A snapshot that covers more records than the log holds (its log lost) or that the
        agent cannot load is skipped; the whole log is replayed instead. Call it once, right
        after opening: it releases :attr:`records`.

        Raises:
            ValueError: if the agent rejects a snapshot it should be able to load.
        """
        start = 0
        for covered, path in reversed(self.snapshots()):
            if covered > len(self.records):
                continue
            try:
                agent.load(path)
            except NotImplementedError:
                break
            start = covered
            break
        rest = self.records[start:]
        if rest:
            agent.replay([r.experience for r in rest], [r.history for r in rest])
        seeds = [r.experience for r in self.records if r.seed]
        self.records = []
        return Restored(start, len(rest), seeds)

    def close(self) -> None:
        """Close the log (every record is already on disk)."""
        self._log.close()
