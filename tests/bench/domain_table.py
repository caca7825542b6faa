"""Benchmark: TEXPLORE on every benchmark domain of the release, against per-domain goals.

Each row runs the experiment runner's own command line, ``experiment --agent texplore --env
E --nepisodes N --seeds LIST --rollouts R`` plus the row's flags (a fixed rollout budget per
action, no larger than what the release managed in 0.1 s of planning on the development
machine), as a child process writing its usual run directory (one CSV per seed,
``summary.csv``, ``learning_curve.png``). The script then reads the CSVs and prints, per row:
the goal's figure and whether it is met, the first episode at which each seed reaches the
goal's level, the mean of the goal's window with its 95% t-interval over seeds, wall
seconds per step (the trials' own clocks), and the peak RSS of the run's largest process.
``--rollouts R`` runs the rows with a smaller budget (their goals allow any budget up to the
row's), into run directories ``ROW-rR``; ``--rollouts 0`` with the release's real-time
default instead (planning for 1 / actrate seconds per action), into ``ROW-realtime``.
``--report DIR`` re-reads the run directories under DIR without running anything. Prints
figures only; asserts nothing.

    python tests/bench/domain_table.py --rows fuelworld taxi --seeds 1-5 --out /tmp/table
    python tests/bench/domain_table.py --report /tmp/table
"""

from __future__ import annotations

import argparse
import csv
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import stats

from rl_experiment.config import parse_seeds


@dataclass(frozen=True)
class Row:
    """One domain's run and goal.

    ``window`` is the 1-based, inclusive range of episodes (steps on step-by-step domains)
    whose mean reward the goal reads; ``level`` is the goal's reward level, against which
    "first reached" is taken per seed; ``check`` says whether a seed's rewards and steps meet
    the goal; ``memory_mb`` (if set) is a peak-RSS limit that the goal also requires.
    """

    name: str
    env: str
    nepisodes: int
    rollouts: int
    goal: str
    window: tuple[int, int]
    level: float
    check: Callable[[np.ndarray, np.ndarray], bool]
    flags: tuple[str, ...] = ()
    memory_mb: float = 0.0
    release: str = ""
    by_steps: bool = False

    def command(self, seeds: str, out: Path, workers: int, config: bool) -> list[str]:
        """Return the experiment command line of this row (with its config file)."""
        extra = ["--config", str(CONFIGS / f"{self.name}.yaml")] if config else []
        return ["experiment", "--agent", "texplore", "--env", self.env, "--nepisodes",
                str(self.nepisodes), "--seeds", seeds, "--rollouts", str(self.rollouts),
                *self.flags, *extra, "--workers", str(workers), "--plot", "--out", str(out)]

    @property
    def has_config(self) -> bool:
        """Whether the row has a per-domain config file (``rl_agent/config/ROW.yaml``)."""
        return (CONFIGS / f"{self.name}.yaml").exists()


def _window_mean(lo: int, hi: int, at_least: float) -> Callable[[np.ndarray, np.ndarray], bool]:
    return lambda rewards, steps: bool(rewards[lo - 1:hi].mean() >= at_least)


def _taxi(rewards: np.ndarray, steps: np.ndarray) -> bool:
    return bool((steps < 1000).any() and rewards[40:50].mean() >= -50)


def _cartpole(rewards: np.ndarray, steps: np.ndarray) -> bool:
    return bool((steps[:50] >= 200).any())


def _lightworld(rewards: np.ndarray, steps: np.ndarray) -> bool:
    blocks = rewards[1000:].reshape(-1, 100).sum(axis=1)
    return bool(blocks.size and (blocks > 0).all())


def _car_learned(rewards: np.ndarray, steps: np.ndarray) -> bool:
    return bool(_first_run(rewards, CAR_LEARNED, 3) <= 3)


#: The per-domain config files (ROS 2 parameters files of the agent node, which
#: ``experiment --config`` reads too).
CONFIGS = Path(__file__).resolve().parents[2] / "rl_agent" / "config"

#: The car2to5 row's "learned": three episodes in a row at this reward or better (the car
#: demo's criterion: within 100 of the near-optimal controller's -223.3).
CAR_LEARNED = -323.3

ROWS = {row.name: row for row in (
    Row("fuelworld", "fuelworld", 30, 1200, "mean of episodes 21-30 >= -250", (21, 30), -250,
        _window_mean(21, 30, -250), release="-452"),
    Row("taxi", "taxi", 50, 500, "delivers in every seed; mean of episodes 41-50 >= -50",
        (41, 50), -50, _taxi, release="never delivers"),
    Row("car2to7", "car2to7", 20, 300, "mean of episodes 11-20 >= -1200", (11, 20), -1200,
        _window_mean(11, 20, -1200), release="-2337"),
    Row("cartpole", "cartpole", 50, 500, ">= 200 steps by episode 50", (41, 50), 200,
        _cartpole, release="~23 steps", by_steps=True),
    Row("mcar", "mcar", 20, 500, "peak RSS < 1 GB; mean of episodes 11-20 >= -150", (11, 20),
        -150, _window_mean(11, 20, -150), memory_mb=1024, release="out of memory"),
    Row("mcar-m5", "mcar", 20, 500, "mean of episodes 11-20 >= -65", (11, 20), -65,
        _window_mean(11, 20, -65), flags=("--model", "m5tree", "--nstates", "10"),
        release="-65"),
    Row("lightworld", "lightworld", 2000, 500,
        "positive reward in every 100-step block after step 1000", (1001, 2000), 0.0,
        _lightworld, release="0"),
    Row("car2to5", "car2to5", 10, 100, "learned by episode 3 in every seed", (3, 10),
        CAR_LEARNED, _car_learned, flags=("--model", "m5tree", "--history", "2"),
        release="11 (the paper's physical car)"),
)}


def _first_run(values: np.ndarray, level: float, length: int) -> int:
    """First 1-based index starting ``length`` values in a row at ``level`` or more."""
    ok = values >= level
    for i in range(len(ok) - length + 1):
        if ok[i:i + length].all():
            return i + 1
    return len(values) + 1


def read_run(out: Path) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Return seed -> (rewards, steps, wall seconds) per episode from a run directory."""
    runs = {}
    for path in sorted(out.glob("seed-*.csv")):
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        if rows:
            runs[int(rows[0]["seed"])] = tuple(
                np.array([float(r[k]) for r in rows]) for k in ("reward", "steps",
                                                                "wall_seconds"))
    return runs


def summarize(row: Row, out: Path) -> dict:
    """Return the row's figures from its run directory."""
    runs = read_run(out)
    if not runs:
        return {"row": row.name, "missing": True}
    complete = {s: r for s, r in runs.items() if len(r[0]) >= row.nepisodes}
    lo, hi = row.window
    means, firsts, met = [], [], []
    for rewards, steps, _ in complete.values():
        values = steps if row.by_steps else rewards
        means.append(values[lo - 1:hi].mean())
        reached = np.flatnonzero(values >= row.level)
        firsts.append(int(reached[0]) + 1 if reached.size else None)
        met.append(row.check(rewards, steps))
    n = len(means)
    half = (stats.t.ppf(0.975, n - 1) * np.std(means, ddof=1) / np.sqrt(n)) if n > 1 else 0.0
    steps_total = sum(r[1].sum() for r in runs.values())
    seconds = sum(r[2].sum() for r in runs.values())
    peak = _peak_mb(out)
    memory_ok = not row.memory_mb or (peak is not None and peak < row.memory_mb)
    return {"row": row.name, "seeds": sorted(runs), "complete": sorted(complete),
            "window_mean": float(np.mean(means)) if means else None, "ci95": float(half),
            "per_seed": [round(float(m), 1) for m in means], "first_reached": firsts,
            "seeds_met": int(sum(met)), "met": bool(met) and all(met) and memory_ok
            and len(complete) == len(runs), "s_per_step": seconds / max(steps_total, 1),
            "peak_rss_mb": peak}


def _peak_mb(out: Path) -> float | None:
    path = out / "peak_rss_mb.txt"
    return float(path.read_text()) if path.exists() else None


def run_row(row: Row, seeds: str, out: Path, workers: int, config: bool) -> None:
    """Run the row's experiment into ``out`` and record its largest process's peak RSS."""
    cmd = row.command(seeds, out, workers, config)
    print("$", shlex.join(cmd), file=sys.stderr, flush=True)
    start = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)  # its own and its workers' peak (kB)
    child.returncode = code = os.waitstatus_to_exitcode(status)
    if out.is_dir():  # not when the command was refused
        (out / "peak_rss_mb.txt").write_text(f"{usage.ru_maxrss / 1024:.1f}")
    print(f"{row.name}: exit {code}, {time.perf_counter() - start:.0f} s", file=sys.stderr,
          flush=True)


def print_table(results: list[dict], variant: str) -> None:
    """Print one markdown line per row."""
    print(f"| row ({variant}) | goal | window mean (95% +-) | per seed | first reached, per "
          "seed | seeds met | met | s/step | peak RSS MB | release |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        row = ROWS[r["row"]]
        if r.get("missing"):
            print(f"| {row.name} | {row.goal} | not run | | | | | | | {row.release} |")
            continue
        mean = "-" if r["window_mean"] is None else f"{r['window_mean']:.1f} ({r['ci95']:.1f})"
        peak = "-" if r["peak_rss_mb"] is None else f"{r['peak_rss_mb']:.0f}"
        partial = "" if r["complete"] == r["seeds"] else f" ({len(r['complete'])} complete)"
        print(f"| {row.name} | {row.goal} | {mean} | {r['per_seed']} | {r['first_reached']} | "
              f"{r['seeds_met']}/{len(r['seeds'])}{partial} | {'yes' if r['met'] else 'no'} | "
              f"{r['s_per_step']:.3f} | {peak} | {row.release} |")


def main() -> None:
    """Parse the command line, run the rows (unless --report), print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS),
                        metavar="ROW", help=f"rows to run (default: all: {', '.join(ROWS)})")
    parser.add_argument("--seeds", default="1-5",
                        help="seeds, as for experiment --seeds (default 1-5)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="parallel trials per row (default: the number of CPUs)")
    parser.add_argument("--out", type=Path, default=Path("results/domain-table"),
                        help="directory for the rows' run directories, one per row "
                        "(default results/domain-table)")
    parser.add_argument("--config", action="store_true",
                        help="run each row with its config file rl_agent/config/ROW.yaml "
                        "(rows without one are skipped); run directories ROW-config")
    parser.add_argument("--rollouts", type=int, metavar="R",
                        help="a smaller fixed rollout budget per action than the rows' own "
                        "(the goals allow any budget up to it); run directories ROW-rR. 0: "
                        "the release's real-time default instead (1 / actrate seconds of "
                        "planning per action, so the figures depend on the machine's load); "
                        "run directories ROW-realtime")
    parser.add_argument("--report", type=Path, metavar="DIR",
                        help="only read the rows' run directories under DIR and print")
    args = parser.parse_args()
    try:
        parse_seeds(args.seeds)
    except ValueError as exc:
        parser.error(str(exc))
    base = args.report or args.out
    names = [n for n in args.rows if ROWS[n].has_config or not args.config]
    rows = {n: ROWS[n] for n in names}
    suffix = "-config" if args.config else ""
    variant = "config" if args.config else "defaults"
    if args.rollouts is not None:
        largest = min((row.rollouts for row in rows.values()), default=0)
        if not 0 <= args.rollouts <= largest:
            parser.error(f"--rollouts must be 0 to {largest} (the smallest budget of the rows)")
        rows = {n: replace(row, rollouts=args.rollouts) for n, row in rows.items()}
        suffix += f"-r{args.rollouts}" if args.rollouts else "-realtime"
        variant += f", {args.rollouts} rollouts" if args.rollouts else ", real time"
    if not args.report:
        for name in names:
            target = base / f"{name}{suffix}"
            if target.exists() and any(target.iterdir()):
                parser.error(f"{target} exists and is not empty (use --report to read it)")
        for name in names:
            run_row(rows[name], args.seeds, base / f"{name}{suffix}", args.workers, args.config)
    print_table([summarize(rows[name], base / f"{name}{suffix}") for name in names], variant)


if __name__ == "__main__":
    main()
