"""Benchmark: CPU time per step of the tabular agents on Taxi, and the planners' time cap.

Runs ``qlearner``, ``sarsa``, ``dyna`` and ``rmax`` (the release's defaults) on ``taxi``
through the experiment runner's loop (``rl_experiment.runner.trial``) and prints the CPU
microseconds per step of each (the median of ``--repeats`` runs, after a one-episode
warm-up that loads the compiled code). With ``--release BINARY`` (the original C++ runner,
whose stdout ends with ``TOTAL_STEPS n``) it runs the same command lines with it,
interleaved with ours so that a change of load hits both alike, and prints the ratios.
Then it prints how long a planning call that cannot converge takes against its time cap.
Prints figures only; asserts nothing.

    python tests/bench/tabular_speed.py --release /tmp/release/build/rl_experiment
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import time
from collections.abc import Callable

import numpy as np

from rl_agent.models.model import Model, Prediction
from rl_agent.planners.policy_iteration import PolicyIteration
from rl_agent.planners.sweeping import PrioritizedSweeping
from rl_agent.planners.value_iteration import ValueIteration
from rl_experiment import resolve, trial

#: Episodes per run of each agent (R-MAX and Dyna cost far more per step early on).
EPISODES = {"qlearner": 300, "sarsa": 300, "dyna": 50, "rmax": 50}


def ours(agent: str, episodes: int, seed: int) -> tuple[float, int]:
    """Run one trial through the runner's loop; return (CPU seconds, steps)."""
    config = resolve(agent, "taxi", {}, nepisodes=episodes)
    start = time.process_time()
    steps = sum(episode.steps for episode in trial(config, seed))
    return time.process_time() - start, steps


def release(binary: str, agent: str, episodes: int, seed: int) -> tuple[float, int]:
    """Run the release's runner with the same command line; return (CPU seconds, steps).

    Raises:
        RuntimeError: if it fails or does not print its step count.
    """
    command = [binary, "--agent", agent, "--env", "taxi", "--seed", str(seed),
               "--nepisodes", str(episodes)]
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                          text=True) as proc:
        out = proc.stdout.read()
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    found = re.search(r"TOTAL_STEPS (\d+)", out)
    if proc.returncode != 0 or found is None:
        raise RuntimeError(f"{' '.join(command)} failed (exit {proc.returncode})")
    return usage.ru_utime + usage.ru_stime, int(found.group(1))


def per_step(run: Callable[[], tuple[float, int]]) -> tuple[float, int]:
    """Return (CPU microseconds per step, steps) of one run."""
    cpu, steps = run()
    return 1e6 * cpu / steps, steps


def speeds(agents: list[str], seed: int, repeats: int, binary: str | None) -> None:
    """Print each agent's CPU per step (and the release's, and the ratio)."""
    for agent in agents:
        ours(agent, 1, seed)  # warm-up: imports, compiled code loaded from the cache
    header = f"{'agent':9} {'episodes':>8} {'steps':>8} {'ours us/step':>13}"
    if binary:
        header += f" {'steps':>8} {'release us/step':>16} {'ratio':>7}"
    print(header)
    for agent in agents:
        n = EPISODES[agent]
        mine, theirs = [], []
        for _ in range(repeats):  # interleaved
            mine.append(per_step(lambda agent=agent, n=n: ours(agent, n, seed)))
            if binary:
                theirs.append(per_step(lambda agent=agent, n=n: release(binary, agent, n, seed)))
        us = statistics.median(m[0] for m in mine)
        line = f"{agent:9} {n:8} {mine[0][1]:8} {us:13.2f}"
        if binary:
            them = statistics.median(t[0] for t in theirs)
            line += f" {theirs[0][1]:8} {them:16.2f} {us / them:6.1f}x"
        print(line, flush=True)


class _Ring(Model):
    """A ring of 1000 states paying 1 a step: with gamma 1 the values never settle."""

    def update(self, experiences: object) -> bool:
        return False

    def query(self, state: np.ndarray, action: int) -> Prediction:
        nxt = np.array([[(state[0] + 1) % 1000]], dtype=float)
        return Prediction(nxt, np.ones(1), 1.0, 0.0, 1.0, True)

    def copy(self) -> _Ring:
        return self


def time_cap(max_time: float) -> None:
    """Print the wall time of a planning call that stops at its time cap, per planner."""
    print(f"a planning call that cannot converge, time cap {max_time} s:")
    for cls in (ValueIteration, PolicyIteration, PrioritizedSweeping):
        planner = cls(2, gamma=1.0, max_time=max_time, seed=0)
        planner.set_model(_Ring())
        start = time.perf_counter()
        planner.best_action(np.zeros(1))
        took = time.perf_counter() - start
        stats = planner.last_plan
        print(f"  {cls.__name__:19} {took:6.3f} s wall, {stats.loops} loops, "
              f"converged {stats.converged}")


def main() -> None:
    """Parse the command line and run the benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--release", metavar="BINARY", help="the release's rl_experiment")
    parser.add_argument("--agents", default=",".join(EPISODES), help="comma-separated")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=3, help="the median of this many")
    for agent, n in EPISODES.items():
        parser.add_argument(f"--{agent}-episodes", type=int, default=n)
    parser.add_argument("--max-time", type=float, default=0.2, help="of the time-cap case")
    args = parser.parse_args()
    for agent in EPISODES:
        EPISODES[agent] = getattr(args, f"{agent}_episodes")
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    speeds(args.agents.split(","), args.seed, args.repeats, args.release)
    time_cap(args.max_time)


if __name__ == "__main__":
    main()
