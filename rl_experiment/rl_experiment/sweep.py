"""Running trials: in this process, in local worker processes, or on Ray.

Every trial writes its own CSV (:func:`run_trial`) wherever it runs, so a seed's file is
the same whatever the backend and the number of workers. Local workers are spawned (never
forked: numba and agents' threads are not fork-safe) and take seeds from a queue. An
interrupt (SIGINT) stops every worker through its own KeyboardInterrupt, so each closes
its agent and leaves a valid partial CSV.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import signal
import time
import traceback
from collections.abc import Callable
from contextlib import closing
from pathlib import Path
from typing import Any

from rl_experiment.config import ExperimentConfig
from rl_experiment.progress import Progress
from rl_experiment.results import RunWriter, run_path
from rl_experiment.runner import Episode, trial

#: Seconds a stopped worker gets to close its agent and files before it is terminated.
STOP_TIMEOUT = 10.0
RAY_HINT = (
    "--backend ray needs Ray, an optional extra: scripts/setup.sh --ray "
    "(or pip install -r requirements/lock-ray.txt)"
)


class TrialError(RuntimeError):
    """A trial failed in a worker; the message holds the worker's traceback."""


def run_trial(
    config: ExperimentConfig,
    seed: int,
    out: Path,
    report: Callable[[Episode], None] | None = None,
) -> None:
    """Run the trial of ``seed``, writing each episode to its CSV in ``out`` as it ends."""
    with RunWriter(run_path(out, seed), config, seed) as writer:
        with closing(trial(config, seed)) as run:
            for episode in run:
                writer.write(episode)
                if report is not None:
                    report(episode)


def run_local(config: ExperimentConfig, out: Path, workers: int, progress: Progress) -> None:
    """Run every seed's trial in ``min(workers, seeds)`` spawned processes.

    Raises:
        KeyboardInterrupt: if interrupted (the workers are interrupted too).
        TrialError: if a trial fails or a worker dies; the others are stopped.
    """
    context = multiprocessing.get_context("spawn")
    tasks, events = context.Queue(), context.Queue()
    count = min(workers, len(config.seeds))
    for seed in [*config.seeds, *[None] * count]:
        tasks.put(seed)
    processes = [
        context.Process(target=_worker, args=(config, out, tasks, events), daemon=True)
        for _ in range(count)
    ]
    for process in processes:
        process.start()
    try:
        _collect(len(config.seeds), processes, events, progress)
    except BaseException:
        for process in processes:
            if process.is_alive():
                os.kill(process.pid, signal.SIGINT)
        raise
    finally:
        deadline = time.monotonic() + STOP_TIMEOUT
        for process in processes:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.terminate()
                process.join()


def _collect(
    trials: int,
    processes: list[multiprocessing.process.BaseProcess],
    events: Any,
    progress: Progress,
) -> None:
    """Read the workers' events until ``trials`` trials are done."""
    finished = 0
    while finished < trials:
        try:
            kind, seed, value = events.get(timeout=1.0)
        except queue.Empty:
            codes = [p.exitcode for p in processes]
            if any(code not in (None, 0) for code in codes) or None not in codes:
                raise TrialError(f"worker processes stopped early (exit codes {codes})") from None
            continue
        if kind == "progress":
            progress.advance(value)
        elif kind == "done":
            finished += 1
        elif kind == "error":
            raise TrialError(f"the trial of seed {seed} failed:\n{value}")
        else:
            raise KeyboardInterrupt


def _worker(config: ExperimentConfig, out: Path, tasks: Any, events: Any) -> None:
    _interrupt_once()
    seed = None
    try:
        while (seed := tasks.get()) is not None:
            reporter = _Reporter(events, seed)
            run_trial(config, seed, out, reporter)
            reporter.flush()
            events.put(("done", seed, None))
    except KeyboardInterrupt:
        events.put(("interrupted", seed, None))
    except BaseException:
        events.put(("error", seed, traceback.format_exc()))


def _interrupt_once() -> None:
    """Make the first SIGINT raise KeyboardInterrupt and ignore later ones (cleanup runs)."""

    def handler(signum: int, frame: object) -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)


class _Reporter:
    """Sends a worker's finished-episode count to the parent at most five times a second."""

    def __init__(self, events: Any, seed: int) -> None:
        self.events, self.seed = events, seed
        self.pending, self.sent_at = 0, time.monotonic()

    def __call__(self, episode: Episode) -> None:
        self.pending += 1
        if time.monotonic() - self.sent_at >= 0.2:
            self.flush()

    def flush(self) -> None:
        if self.pending:
            self.events.put(("progress", self.seed, self.pending))
        self.pending, self.sent_at = 0, time.monotonic()


def run_ray(config: ExperimentConfig, out: Path, workers: int, progress: Progress) -> None:
    """Run every seed's trial as a Ray task (one CPU each); ``out`` must be visible to them.

    Uses the running Ray instance if there is one, else connects to ``RAY_ADDRESS`` if set,
    else starts a local instance of ``workers`` CPUs (and shuts it down at the end).

    Raises:
        ImportError: if Ray is not installed (the message says how to install it).
        KeyboardInterrupt: if interrupted (the running tasks are cancelled).
        TrialError: if a trial fails.
    """
    try:
        import ray
    except ImportError:
        raise ImportError(RAY_HINT) from None
    started = not ray.is_initialized()
    if started:
        local = "RAY_ADDRESS" not in os.environ
        ray.init(**({"num_cpus": workers, "include_dashboard": False} if local else {}))
    remote = ray.remote(num_cpus=1)(run_trial)
    pending = {remote.remote(config, seed, out): seed for seed in config.seeds}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            seed = pending.pop(ready[0])
            try:
                ray.get(ready[0])
            except ray.exceptions.RayTaskError as exc:
                raise TrialError(f"the trial of seed {seed} failed:\n{exc}") from None
            progress.advance(config.nepisodes)
    finally:
        for ref in pending:
            ray.cancel(ref)
        if started:
            ray.shutdown()
