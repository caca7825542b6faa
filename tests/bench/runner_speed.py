"""Benchmark: steps per second of the experiment runner's loop, and its overhead.

Two cases: ``qlearner`` on ``taxi`` (goal: >= 20,000 steps/s), and the ``texplore``
preset on ``fuelworld`` with a fixed number of UCT rollouts per action ("simulated time").
Each is timed three ways over the same seeds, so the step counts agree: calling the env and
agent directly in a bare loop, the runner's loop (``rl_experiment.runner.trial``), and the
runner with its per-episode CSV rows (``rl_experiment.sweep.run_trial``); with a slow
agent the difference is within run-to-run noise (the machine's load). ``--profile``
adds where the time of the runner's loop goes (cProfile, top functions by own time).
Prints figures only; asserts nothing.

    python tests/bench/runner_speed.py --episodes 1000 --texplore-episodes 3 --rollouts 50
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from rl_agent import make_agent
from rl_env import make
from rl_env.registry import spec
from rl_experiment import ExperimentConfig, resolve, trial
from rl_experiment.sweep import run_trial


def direct(config: ExperimentConfig, seed: int) -> int:
    """Run the trial with no runner at all; return the steps taken."""
    env = make(config.env, seed=seed, **config.env_options)
    agent = make_agent(config.agent, env.description, seed=seed + 1, **config.agent_options)
    agent.seed_with(env.seed_experiences())
    cap, total = spec(config.env).max_steps, 0
    for _ in range(config.nepisodes):
        env.reset()
        action = agent.first_action(env.sensation())
        steps = 0
        while True:
            reward = env.apply(action)
            steps += 1
            if env.terminal():
                agent.last_action(reward)
                break
            if steps == cap:
                agent.next_action(reward, env.sensation())
                break
            action = agent.next_action(reward, env.sensation())
        total += steps
    agent.close()
    return total


def runner_loop(config: ExperimentConfig, seed: int) -> int:
    """Run the trial through the runner's loop; return the steps taken."""
    return sum(episode.steps for episode in trial(config, seed))


def runner_csv(config: ExperimentConfig, seed: int) -> int:
    """Run the trial as the command does, writing its CSV; return the steps taken."""
    steps: list[int] = []
    with tempfile.TemporaryDirectory() as out:
        run_trial(config, seed, Path(out), lambda episode: steps.append(episode.steps))
    return sum(steps)


def report(title: str, config: ExperimentConfig, seeds: list[int], repeats: int,
           profile: bool) -> None:
    """Print the three rates of one case and the runner's overhead."""
    runner_loop(replace(config, nepisodes=1), seeds[0])  # warm-up: imports, numba caches
    ways = {"direct": direct, "runner loop": runner_loop, "runner + CSV": runner_csv}
    rates = dict.fromkeys(ways, 0.0)
    steps = dict.fromkeys(ways, 0)
    for _ in range(repeats):  # interleaved, so that a change of load hits every way alike
        for name, fn in ways.items():
            start = time.perf_counter()
            steps[name] = sum(fn(config, seed) for seed in seeds)
            rates[name] = max(rates[name], steps[name] / (time.perf_counter() - start))
    for name in ways:
        print(f"  {name:13} {rates[name]:12,.1f} steps/s  ({steps[name]} steps)")
    for name in ("runner loop", "runner + CSV"):
        overhead = rates["direct"] / rates[name] - 1
        extra = 1e6 * (1 / rates[name] - 1 / rates["direct"])
        print(f"  {name} overhead vs direct: {overhead:+.1%} ({extra:+.2f} us per step)")
    if profile:
        profiler = cProfile.Profile()
        profiler.runcall(runner_loop, config, seeds[0])
        print(f"  where the runner loop's time goes ({title}, seed {seeds[0]}):")
        pstats.Stats(profiler).sort_stats("tottime").print_stats(12)


def main() -> None:
    """Parse the command line and time both cases."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000, help="qlearner episodes per seed")
    parser.add_argument("--texplore-episodes", type=int, default=3)
    parser.add_argument("--rollouts", type=int, default=50, help="texplore rollouts per action")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3, help="keep the best of this many")
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    seeds = list(range(1, args.seeds + 1))
    q = resolve("qlearner", "taxi", {}, nepisodes=args.episodes)
    print(f"qlearner on taxi, {args.episodes} episodes x {args.seeds} seeds "
          "(goal >= 20,000 steps/s):")
    report("qlearner on taxi", q, seeds, args.repeats, args.profile)
    t = resolve("texplore", "fuelworld", {"rollouts": args.rollouts},
                nepisodes=args.texplore_episodes)
    print(f"texplore on fuelworld, {args.rollouts} rollouts per action, "
          f"{args.texplore_episodes} episodes x {args.seeds} seeds:")
    report("texplore on fuelworld", t, seeds, 1, args.profile)


if __name__ == "__main__":
    main()
