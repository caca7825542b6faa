"""Result files: one CSV per trial, ``config.json``, and the summary over seeds.

A run's directory holds ``seed-<s>.csv`` for each seed (header first, then one row per
episode, flushed as it ends, so an interrupted run leaves valid partial files),
``config.json`` (the configuration, every option resolved, plus a ``run`` section with the
command line and versions; the file is itself a valid ``--config``) and, once every trial
has finished, ``summary.csv`` (per episode: seeds, mean reward, half-width of its 95%
Student-t interval).
"""

from __future__ import annotations

import csv
import importlib.metadata as metadata
import json
import platform
import subprocess
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from rl_experiment.config import ExperimentConfig
from rl_experiment.runner import Episode

COLUMNS = ("seed", "episode", "reward", "steps", "wall_seconds", "agent", "env", "options_hash")
SUMMARY_COLUMNS = ("episode", "seeds", "mean", "ci95")
VERSIONED = ("rl_experiment", "rl_agent", "rl_env", "rl_common", "numpy", "numba", "scipy")


def run_path(out: Path, seed: int) -> Path:
    """Return the CSV path of the trial of ``seed`` in the run directory ``out``."""
    return out / f"seed-{seed}.csv"


class RunWriter:
    """Writes one trial's CSV: the header at once, then each episode's row, flushed."""

    def __init__(self, path: Path, config: ExperimentConfig, seed: int) -> None:
        self.file = open(path, "w", newline="")
        self.writer = csv.writer(self.file)
        self.fixed = (config.agent, config.env, config.options_hash)
        self.seed = seed
        self.writer.writerow(COLUMNS)
        self.file.flush()

    def write(self, episode: Episode) -> None:
        """Append the row of ``episode`` and flush it."""
        number, reward, steps, seconds = episode
        self.writer.writerow((self.seed, number, reward, steps, f"{seconds:.6f}", *self.fixed))
        self.file.flush()

    def close(self) -> None:
        """Close the file."""
        self.file.close()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def read_rewards(path: Path) -> np.ndarray:
    """Return the reward column of a trial's CSV, in episode order."""
    with open(path, newline="") as f:
        return np.array([float(row["reward"]) for row in csv.DictReader(f)])


def versions() -> dict[str, str | None]:
    """Return the versions of Python, the packages that decide results, and the git commit."""
    found: dict[str, str | None] = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    try:
        git = subprocess.run(
            ["git", "-C", str(Path(__file__).parent), "describe", "--always", "--dirty"],
            capture_output=True, text=True, timeout=10,
        )
        found["git"] = git.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        found["git"] = None
    return found


def write_config(out: Path, config: ExperimentConfig, run: dict[str, Any]) -> Path:
    """Write ``config.json`` in ``out``: the configuration, then ``run`` (not read back)."""
    path = out / "config.json"
    data = {**config.to_dict(), "run": {"options_hash": config.options_hash, **run}}
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


@dataclass(frozen=True)
class Summary:
    """Per-episode statistics over trials.

    Attributes:
        seeds: number of trials.
        mean: mean reward of each episode (index 0 is episode 1).
        ci95: half-width of the 95% Student-t interval of each mean (NaN for one trial).
    """

    seeds: int
    mean: np.ndarray
    ci95: np.ndarray


def summarize(rewards: list[np.ndarray]) -> Summary:
    """Return the statistics of the episodes that every trial in ``rewards`` has."""
    length = min(len(r) for r in rewards)
    table = np.array([r[:length] for r in rewards])
    n = len(rewards)
    if n == 1:
        return Summary(1, table[0], np.full(length, np.nan))
    from scipy import stats  # here: importing it costs the command's start-up a second

    half = stats.t.ppf(0.975, n - 1) * table.std(axis=0, ddof=1) / np.sqrt(n)
    return Summary(n, table.mean(axis=0), half)


def write_summary(path: Path, summary: Summary) -> None:
    """Write ``summary`` as a CSV of SUMMARY_COLUMNS."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(SUMMARY_COLUMNS)
        for i, (mean, half) in enumerate(zip(summary.mean, summary.ci95, strict=True)):
            writer.writerow((i + 1, summary.seeds, float(mean), float(half)))
