"""Benchmark: how fast an agent learns a domain, over several seeds (sequential agent).

Runs ``--agent`` on ``--env`` for each of ``--seeds`` and ``--episodes`` episodes each, in
the loop of ``rl_experiment`` (an episode ends at a terminal state or at the domain's step
cap: 1000 steps, 100 for the car tasks), with the environment's seed experiences first.
Prints, per episode, the mean reward over seeds and its 95% interval (Student t), then per
seed the episode at which the 5-episode moving average first reaches 90% of its final
level (the mean of the last 5 episodes; "90%" measured on the distance from the first
episode's reward). For the car tasks it also prints the reward of a near-optimal
controller (exhaustive 3-step lookahead on the true simulator). ``--csv FILE`` writes one
row per (seed, episode). Progress goes to stderr. Prints figures only; asserts nothing.

    python tests/bench/sample_efficiency.py --agent texplore --env car2to5 --model m5tree \\
        --history 2 --planner-bins --rollouts 100 --seeds 0-4 --episodes 20
"""

from __future__ import annotations

import argparse
import copy
import csv
import itertools
import sys
import time

import numpy as np
from scipy import stats

from rl_agent import agent_options, make_agent
from rl_env import make
from rl_env.registry import spec
from rl_experiment.config import parse_seeds
from rl_experiment.runner import episodes


def run_seed(args: argparse.Namespace, seed: int) -> list[tuple[float, int]]:
    """Return (reward sum, steps) for every episode of one seed (the experiment runner's loop)."""
    env = make(args.env, seed=seed)
    accepted = agent_options(args.agent)
    options = {"rollouts": args.rollouts} if args.rollouts and "rollouts" in accepted else {}
    if args.model:
        options["model"] = args.model
    if args.planner:
        options["planner"] = args.planner
    if args.gamma is not None:
        options["gamma"] = args.gamma
    if args.history:
        options["history"] = args.history
    if args.planner_bins:
        options["bins"] = ",".join(str(b) for b in env.planner_bins)
    elif args.nstates:
        options["nstates"] = args.nstates
    agent = make_agent(args.agent, env.description, seed=seed + 1, **options)
    agent.seed_with(env.seed_experiences())
    cap = spec(args.env).max_steps
    out = []
    try:
        for e in episodes(env, agent, args.episodes, cap):
            print(f"seed {seed} episode {e.episode}: reward {e.reward:.1f}, {e.steps} steps, "
                  f"{e.seconds:.1f} s", file=sys.stderr, flush=True)
            out.append((e.reward, e.steps))
        return out
    finally:
        agent.close()


def lookahead_reward(name: str, seed: int, depth: int = 3) -> float:
    """Reward of one episode of exhaustive ``depth``-step lookahead on the true simulator."""
    env = make(name, seed=seed)
    env.reset()
    total = 0.0
    for _ in range(spec(name).max_steps):
        best, best_action = -np.inf, 0
        for plan in itertools.product(range(env.num_actions), repeat=depth):
            sim = copy.deepcopy(env)
            value = sum(sim.apply(a) for a in plan)
            if value > best:
                best, best_action = value, plan[0]
        total += env.apply(best_action)
    return total


def learned_by(rewards: np.ndarray) -> int:
    """First episode (1-based) whose 5-episode moving average reaches 90% of the final level."""
    final = rewards[-5:].mean()
    target = rewards[0] + 0.9 * (final - rewards[0])
    ma = np.convolve(rewards, np.ones(5) / 5, mode="valid")
    hits = np.flatnonzero(ma >= target) if final >= rewards[0] else np.flatnonzero(ma <= target)
    return int(hits[0]) + 5 if hits.size else len(rewards)


def _seed_list(text: str) -> tuple[int, ...]:
    try:
        return parse_seeds(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    """Return the benchmark's command-line parser."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="texplore", help="the agent (default texplore)")
    parser.add_argument("--env", default="car2to5", help="the domain (default car2to5)")
    parser.add_argument("--model", default="", help="override the agent's model")
    parser.add_argument("--planner", default="", help="override the agent's planner")
    parser.add_argument("--gamma", type=float, default=None, help="override the discount")
    parser.add_argument("--history", type=int, default=0,
                        help="past actions in the model's inputs (default 0)")
    parser.add_argument("--nstates", type=int, default=0,
                        help="bins per feature for planning (default 0: exact states)")
    parser.add_argument("--planner-bins", action="store_true",
                        help="use the domain's per-feature planner bins (car tasks)")
    parser.add_argument("--rollouts", type=int, default=200,
                        help="UCT rollouts per action (0: 1/actrate seconds of wall clock)")
    parser.add_argument("--seeds", type=_seed_list, default=parse_seeds("0-4"),
                        metavar="LIST",
                        help="the seeds, as for experiment --seeds: 0-4 or 1,3,5-7 (default 0-4)")
    parser.add_argument("--episodes", type=int, default=20,
                        help="episodes per seed (default 20)")
    parser.add_argument("--csv", default="", metavar="FILE",
                        help="also write one row per (seed, episode) to FILE")
    return parser


def main() -> None:
    """Parse the command line, run every seed, print the tables."""
    args = build_parser().parse_args()
    start = time.perf_counter()
    results = {seed: run_seed(args, seed) for seed in args.seeds}
    rewards = np.array([[r for r, _ in results[s]] for s in args.seeds])
    print(f"{args.agent} on {args.env}: {len(args.seeds)} seeds x {args.episodes} episodes "
          f"in {time.perf_counter() - start:.0f} s")
    t = stats.t.ppf(0.975, max(1, len(args.seeds) - 1))
    print(f"{'episode':>7} {'mean':>9} {'95% +-':>8}")
    for e in range(args.episodes):
        col = rewards[:, e]
        half = t * col.std(ddof=1) / np.sqrt(len(col)) if len(col) > 1 else 0.0
        print(f"{e + 1:7d} {col.mean():9.1f} {half:8.1f}")
    print("learned by episode (5-episode MA at 90% of final), per seed:",
          [learned_by(r) for r in rewards])
    print("final level (mean of last 5 episodes), per seed:",
          [round(float(r[-5:].mean()), 1) for r in rewards])
    if args.env.startswith("car"):
        ref = [lookahead_reward(args.env, seed) for seed in args.seeds]
        print("near-optimal 3-step lookahead reward, per seed:", [round(r, 1) for r in ref])
    if args.csv:
        with open(args.csv, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["seed", "episode", "reward", "steps"])
            for seed, rows in results.items():
                for e, (reward, steps) in enumerate(rows):
                    writer.writerow([seed, e + 1, reward, steps])


if __name__ == "__main__":
    main()
