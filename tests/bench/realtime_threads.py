"""Benchmark: do the planning and model-learning threads run at once (the GIL released)?

No ROS. Trains texplore's car model (M5 trees, history 2, as docs/benchmarks.md) on
``--train`` experiences of random driving, then runs a ``RealTimePlanner`` (the planning
thread answering at once, ``wait=False``) in three phases of ``--seconds`` each:

- planning alone: the planning thread searches from one root, the model thread idles;
- learning alone: no root, so the planning thread idles; this thread submits held-out
  experiences one at a time and waits for each update (the model thread always busy);
- both: the two at once (each update that changes the model also drops the planner's
  cached predictions, so a rollout then costs more);
- both, apart: the planning thread searches on the model while a plain thread trains a
  copy of it (the planner's model never changes): what is left of the slowdown is the
  two threads' competition for the cores and the GIL.

For each phase it prints the CPU share (``thread_time`` seconds / wall seconds) of the
planning thread, of the model-learning thread and of this (feeding) thread, their sum
(above 1.0 only if two threads ran at the same time), the planning thread's rollouts per
second and the model updates per second. If the compiled hot loops release the GIL, the
planning rate in "both" stays near "planning alone" on a machine with a free core. Prints
figures and the load average; asserts nothing.

    python tests/bench/realtime_threads.py --seconds 20
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time

import numpy as np

from rl_agent.models.factored import FactoredModel
from rl_agent.models.forest import Combination
from rl_agent.planners.base import make_discretizer
from rl_agent.planners.uct import UCT
from rl_agent.realtime import RealTimePlanner
from rl_common import Experience
from rl_env import make


def drive(env_name: str, steps: int, seed: int) -> tuple[list[Experience], list[tuple]]:
    """Return ``steps`` experiences of random driving and the 2-action history before each."""
    env = make(env_name, seed=seed)
    rng = np.random.default_rng(seed)
    experiences, histories, past = [], [], []
    env.reset()
    for step in range(steps):
        if step % 100 == 0:
            env.reset()
            past = []
        state, action = env.sensation(), int(rng.integers(env.num_actions))
        reward = env.apply(action)
        experiences.append(Experience(state, action, reward, env.sensation(), env.terminal()))
        histories.append(tuple(past))
        past = (past + [action])[-2:]
    return experiences, histories


def phase(rt: RealTimePlanner, seconds: float, root: np.ndarray | None,
          feed: list[tuple[Experience, tuple]]) -> dict[str, float]:
    """Run one phase; return its CPU shares, rollouts/s and updates/s."""
    if root is not None:
        rt.act(root, (0, 0), time.perf_counter())
    before = rt.stats
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    fed = 0
    while time.perf_counter() - wall0 < seconds:
        if feed:
            experience, history = feed[fed % len(feed)]
            rt.submit([experience], [history])
            rt.drain(timeout=600)
            fed += 1
        else:
            time.sleep(0.05)
    wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
    after = rt.stats
    shares = {"planning": (after.planner_cpu - before.planner_cpu) / wall,
              "learning": (after.learner_cpu - before.learner_cpu) / wall,
              "feeding": cpu / wall}
    return {**shares, "sum": sum(shares.values()),
            "rollouts/s": (after.rollouts - before.rollouts) / wall,
            "updates/s": (after.updates - before.updates) / wall}


def apart(rt: RealTimePlanner, model: FactoredModel, seconds: float, root: np.ndarray,
          feed: list[tuple[Experience, tuple]]) -> dict[str, float]:
    """Run the "both, apart" phase: plan on ``model``, train a copy in another thread."""
    copy = model.copy()
    stop = threading.Event()
    counts = {"updates": 0, "cpu": 0.0}

    def train() -> None:
        cpu0 = time.thread_time()
        while not stop.is_set():
            experience, history = feed[counts["updates"] % len(feed)]
            copy.update([experience], [history])
            counts["updates"] += 1
        counts["cpu"] = time.thread_time() - cpu0

    rt.act(root, (0, 0), time.perf_counter())
    before = rt.stats
    trainer = threading.Thread(target=train, name="training a copy")
    wall0 = time.perf_counter()
    trainer.start()
    time.sleep(seconds)
    stop.set()
    trainer.join()
    wall = time.perf_counter() - wall0
    after = rt.stats
    shares = {"planning": (after.planner_cpu - before.planner_cpu) / wall,
              "learning": counts["cpu"] / wall, "feeding": 0.0}
    return {**shares, "sum": sum(shares.values()),
            "rollouts/s": (after.rollouts - before.rollouts) / wall,
            "updates/s": counts["updates"] / wall}


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser (every flag has a help text)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="car2to5", help="the car task (default car2to5)")
    parser.add_argument("--seconds", type=float, default=20.0, help="seconds per phase")
    parser.add_argument("--train", type=int, default=300,
                        help="experiences the model is trained on before the phases")
    parser.add_argument("--seed", type=int, default=0, help="seed of the driving and model")
    parser.add_argument("--switch-interval", type=float, default=0.0,
                        help="sys.setswitchinterval seconds: how long a thread holds the GIL "
                             "before it is asked to pass it on (0: Python's default, 5 ms)")
    parser.add_argument("--chunk-ms", type=float, default=2.0,
                        help="the planning thread's chunk of rollouts, in milliseconds")
    return parser


def main() -> None:
    """Train the model, run the three phases, print their figures."""
    args = build_parser().parse_args()
    if args.switch_interval > 0:
        sys.setswitchinterval(args.switch_interval)
    env = make(args.env, seed=args.seed)
    d = env.description
    experiences, histories = drive(args.env, args.train + 200, args.seed)
    model = FactoredModel(d, learner="m5", n_trees=5, combination=Combination.AVERAGE, history=2,
                          seed=args.seed)
    model.update(experiences[: args.train], histories[: args.train])
    planner = UCT(d.num_actions, reward_range=d.reward_range, max_time=None, history=2,
                  discretizer=make_discretizer(d.min_state, d.max_state, 0,
                                               ",".join(str(b) for b in env.planner_bins)),
                  seed=args.seed)
    planner.set_model(model)
    feed = list(zip(experiences[args.train:], histories[args.train:], strict=True))
    root = np.asarray(experiences[0].state, dtype=np.float64)
    options = {"period": 0.1, "wait": False, "chunk_seconds": args.chunk_ms / 1e3}
    rt = RealTimePlanner(model, planner, **options)
    try:
        phase(rt, min(args.seconds, 5.0), root, feed[:5])  # warm-up: compiles, not printed
        results = {
            "planning alone": phase(rt, args.seconds, root, []),
            "learning alone": None,
            "both": None,
            "both, apart": apart(rt, model, args.seconds, root, feed),
        }
    finally:
        rt.close()
    # learning alone: a new planner that is never given a root
    idle = RealTimePlanner(model, planner, **options)
    try:
        results["learning alone"] = phase(idle, args.seconds, None, feed)
    finally:
        idle.close()
    both = RealTimePlanner(model, planner, **options)
    try:
        results["both"] = phase(both, args.seconds, root, feed)
    finally:
        both.close()
    print(f"{args.env}, M5 x5, history 2, {args.train} training experiences, "
          f"{args.seconds:g} s per phase, switch interval {sys.getswitchinterval() * 1e3:g} ms, "
          f"chunk {args.chunk_ms:g} ms; load {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    keys = ("planning", "learning", "feeding", "sum", "rollouts/s", "updates/s")
    print("phase           " + " ".join(f"{k:>11}" for k in keys))
    for name, figures in results.items():
        print(f"{name:<15} " + " ".join(f"{figures[k]:11.2f}" for k in keys))


if __name__ == "__main__":
    main()
