"""Benchmark: TEXPLORE's planner speed, model-update cost and memory (texplore defaults).

For each domain, texplore (five C4.5 trees averaged, with the sequential ``uct`` planner
so that each update and search can be timed on its own; the car tasks on the release's
planning grid, as the experiment runner builds it) runs ``--warmup-steps`` steps in
the experiment runner's loop with a fixed rollout budget, timing every model update:
- train: ``model.update`` (the forests learn the experience);
- publish: re-packing the forests for compiled queries (``packed_form``: the pack and
  an exploration wrapper's bonus arrays);
- re-validate: the planner's ``plan_on_new_model`` after a reported change;
and counting the steps on which the model reported a change against those on which a
prediction on a probe set of visited (state, action) pairs really changed. Then, at that
fixed model, it times ``--rollouts`` rollouts from the current state with the process CPU
clock and prints rollouts and rollout steps per planner CPU-second, the mean rollout
depth, the nodes, model queries per rollout step and the prediction cache's hit rate.

``--explore MODE`` (with ``--n``, ``--v``) plans on the exploration wrapper of that mode.
With ``--rss-steps N`` every domain also runs N steps of texplore with its defaults (the
real-time ``paralleluct``, 10 actions per second, as the release) in a fresh process, printing
the node count and RSS every 250 steps and the process's peak RSS; ``--mcar-episodes E``
runs Mountain Car with the defaults for E episodes the same way. Prints figures only;
asserts nothing.

    python tests/bench/planner_bench.py
    python tests/bench/planner_bench.py --rss-steps 2000 --mcar-episodes 20
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np

from rl_agent.models.exploration import packed_form
from rl_agent.models.model import Change
from rl_env.registry import spec
from rl_experiment import resolve
from rl_experiment.runner import build, episodes, steps

DOMAINS = ("fuelworld", "car2to7", "taxi")


def rss_mb() -> float:
    """Return this process's resident set size in MB (Linux)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def peak_rss_mb() -> float:
    """Return this process's peak resident set size in MB (Linux: VmHWM).

    Not ``getrusage``'s ``ru_maxrss``: a child started with fork and exec keeps the
    parent's peak at the fork there, which hid the memory runs' own peaks.
    """
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:")) / 1024


def loop(env, agent, name: str, count: int):
    """Yield after each episode (or step, on step-by-step domains) of the runner's loop."""
    if spec(name).stepwise:
        yield from steps(env, agent, count)
    else:
        yield from episodes(env, agent, count, spec(name).max_steps)


class UpdateTimer:
    """Wraps an agent's model and planner to time every update and check what changed."""

    def __init__(self, agent, probes: int, seed: int) -> None:
        self.model, self.planner = agent.model, agent.planner
        self.train_ms: list[float] = []
        self.publish_ms: list[float] = []
        self.revalidate_ms: list[float] = []
        self.reported = 0
        self.actual = 0
        self.updates = 0
        self._pairs: list[tuple[np.ndarray, int, tuple[int, ...]]] = []
        self._probes = probes
        self._rng = np.random.default_rng(seed)
        self._update = self.model.update
        self._replan = self.planner.plan_on_new_model
        self.model.update = self._timed_update
        self.planner.plan_on_new_model = self._timed_replan

    def _predict(self) -> list[tuple]:
        out = []
        for state, action, history in self._pairs:
            p = self.model.query(state, action, history)
            out.append((p.next_states.round(9).tobytes(), p.probs.round(9).tobytes(),
                        round(p.reward, 9), round(p.terminal, 9)))
        return out

    def _timed_update(self, experiences, histories=None) -> bool:
        before = self._predict()
        start = time.process_time()
        changed = self._update(experiences, histories)
        middle = time.process_time()
        packed_form(self.model)  # re-pack (and rebuild a wrapper's bonus) now, to time it
        end = time.process_time()
        self.train_ms.append(1e3 * (middle - start))
        self.publish_ms.append(1e3 * (end - middle))
        self.updates += 1
        self.reported += bool(changed & Change.OUTCOMES)  # what the planner re-plans on
        self.actual += before != self._predict()
        for e, h in zip(experiences, histories or [()] * len(experiences), strict=True):
            pair = (np.asarray(e.state, dtype=np.float64), int(e.action), tuple(h))
            if len(self._pairs) < self._probes:
                self._pairs.append(pair)
            elif self._rng.random() < 0.1:
                self._pairs[int(self._rng.integers(self._probes))] = pair
        return changed

    def _timed_replan(self) -> None:
        start = time.process_time()
        self._replan()
        self.revalidate_ms.append(1e3 * (time.process_time() - start))


def fmt_ms(values: list[float]) -> str:
    """Return 'mean / max' of a list of milliseconds."""
    if not values:
        return "-"
    return f"{np.mean(values):.2f} / {np.max(values):.2f}"


def speed(name: str, args: argparse.Namespace) -> dict:
    """Warm texplore up on ``name``, then time fixed rollouts at the fixed model."""
    options = {"rollouts": args.warmup_rollouts, "planner": "uct"}
    if args.explore != "greedy":  # the exploration wrapper, its bonus n and v
        options.update(explore=args.explore, n=args.n, v=args.v)
    env, agent = build(resolve("texplore", name, options), args.seed)
    agent.seed_with(env.seed_experiences())
    timer = UpdateTimer(agent, args.probes, args.seed)
    done = 0
    for e in loop(env, agent, name, 10**9):
        done += e.steps
        if done >= args.warmup_steps:
            break
    planner = agent.planner
    planner.max_rollouts, planner.max_time = args.rollouts, None
    env.reset()  # plan from a start state (the warm-up may stop at a terminal one)
    state, history = env.sensation(), ()
    planner.best_action(state, history)  # compile, fill the caches of this root
    before = planner.stats
    start = time.process_time()
    planner.best_action(state, history)
    cpu = time.process_time() - start
    after = planner.stats
    rollouts = after.rollouts - before.rollouts
    sim_steps = after.steps - before.steps
    queries = after.queries - before.queries
    hits = after.hits - before.hits
    agent.close()
    return {
        "domain": name,
        "steps": done,
        "rollouts_per_s": rollouts / cpu,
        "steps_per_s": sim_steps / cpu,
        "depth": sim_steps / max(rollouts, 1),
        "nodes": after.value_nodes,
        "queries_per_step": queries / max(sim_steps, 1),
        "hit_rate": hits / max(hits + queries, 1),
        "train": fmt_ms(timer.train_ms),
        "publish": fmt_ms(timer.publish_ms),
        "revalidate": fmt_ms(timer.revalidate_ms),
        "update_mean_ms": float(np.mean(timer.train_ms) + np.mean(timer.publish_ms)
                                + (np.sum(timer.revalidate_ms) / max(timer.updates, 1))),
        "reported": timer.reported / max(timer.updates, 1),
        "actual": timer.actual / max(timer.updates, 1),
    }


def memory_run(name: str, count: int, episodic_count: bool, seed: int) -> None:
    """Run texplore with the defaults (0.1 s per action); print nodes and RSS as it goes.

    ``count`` is steps, or episodes when ``episodic_count``. The last line is JSON.
    """
    env, agent = build(resolve("texplore", name, {}), seed)
    agent.seed_with(env.seed_experiences())
    taken, next_print, rows = 0, 250, []
    start = time.perf_counter()
    # step-by-step domains report each step as an episode
    for number, e in enumerate(loop(env, agent, name, 10**9), 1):
        taken += e.steps
        if episodic_count or taken >= next_print:
            row = {"steps": taken, "episodes": number, "nodes": agent.planner.stats.value_nodes,
                   "rss_mb": round(rss_mb(), 1), "seconds": round(time.perf_counter() - start)}
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
            next_print += 250
        if (number if episodic_count else taken) >= count:
            break
    agent.close()
    print(json.dumps({"domain": name, "rows": rows, "peak_rss_mb": round(peak_rss_mb(), 1)}))


def run_memory(name: str, count: int, episodic_count: bool, seed: int) -> dict:
    """Run :func:`memory_run` in a fresh process (a clean peak RSS); return its result."""
    cmd = [sys.executable, __file__, "--memory-child", name, str(count),
           str(int(episodic_count)), "--seed", str(seed)]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    """Parse the options, run the benchmarks, print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--domains", nargs="+", default=list(DOMAINS),
                        help="domains to run (default: %(default)s)")
    parser.add_argument("--warmup-steps", type=int, default=300,
                        help="texplore steps before the model is held fixed (default: 300)")
    parser.add_argument("--warmup-rollouts", type=int, default=100,
                        help="rollouts per action during the warm-up (default: 100)")
    parser.add_argument("--rollouts", type=int, default=1000,
                        help="rollouts timed at the fixed model (default: 1000)")
    parser.add_argument("--probes", type=int, default=100,
                        help="visited (state, action) pairs checked for a real prediction "
                             "change after every update (default: 100)")
    parser.add_argument("--rss-steps", type=int, default=0,
                        help="steps of a real-time (0.1 s per action) run per domain for "
                             "memory (default: 0, skipped)")
    parser.add_argument("--mcar-episodes", type=int, default=0,
                        help="episodes of Mountain Car with the defaults for memory "
                             "(default: 0, skipped)")
    parser.add_argument("--seed", type=int, default=0, help="env seed; agent seed + 1")
    parser.add_argument("--explore", default="greedy",
                        help="texplore's exploration mode for the speed table (default: "
                             "greedy, no wrapper); with --n and --v for the bonus modes")
    parser.add_argument("--n", type=float, default=0.0,
                        help="novelty / unvisited bonus of --explore (default: 0)")
    parser.add_argument("--v", type=float, default=0.0,
                        help="variance bonus of --explore variancenovelty (default: 0)")
    parser.add_argument("--memory-child", nargs=3, metavar=("DOMAIN", "COUNT", "EPISODES"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.memory_child:
        name, count, episodic = args.memory_child
        memory_run(name, int(count), episodic == "1", args.seed)
        return
    print(f"# load: {open('/proc/loadavg').read().split()[:3]}; explore {args.explore}"
          f" (n {args.n}, v {args.v})")
    print("| domain | rollouts/CPU-s | rollout steps/CPU-s | depth | nodes | queries/step "
          "| cache hits | train ms | publish ms | re-validate ms | update mean ms "
          "| changed reported | prediction changed |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.domains:
        r = speed(name, args)
        print(f"| {name} | {r['rollouts_per_s']:,.0f} | {r['steps_per_s']:,.0f} "
              f"| {r['depth']:.1f} | {r['nodes']:,} | {r['queries_per_step']:.3f} "
              f"| {100 * r['hit_rate']:.1f}% | {r['train']} | {r['publish']} "
              f"| {r['revalidate']} | {r['update_mean_ms']:.2f} "
              f"| {100 * r['reported']:.0f}% | {100 * r['actual']:.0f}% |", flush=True)
    runs = [(n, args.rss_steps, False) for n in args.domains if args.rss_steps]
    if args.mcar_episodes:
        runs.append(("mcar", args.mcar_episodes, True))
    if runs:
        print("\n| domain | steps | episodes | nodes (first -> last) | RSS MB at the last "
              "1000 steps (first -> last) | peak RSS MB |")
        print("|---|---|---|---|---|---|")
    for name, count, episodic in runs:
        r = run_memory(name, count, episodic, args.seed)
        rows = r["rows"]
        tail = [row for row in rows if row["steps"] >= rows[-1]["steps"] - 1000] or rows
        print(f"| {name} | {rows[-1]['steps']} | {rows[-1]['episodes']} "
              f"| {rows[0]['nodes']:,} -> {rows[-1]['nodes']:,} "
              f"| {tail[0]['rss_mb']} -> {tail[-1]['rss_mb']} | {r['peak_rss_mb']} |",
              flush=True)


if __name__ == "__main__":
    main()
