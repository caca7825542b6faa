"""Benchmark: the factored forest model's query and update costs, memory, and scikit-learn.

For each domain (Fuel World with C4.5 forests, car velocity 2 -> 7 with M5 forests) and each
experience-set size, the model is trained one experience at a time, as the agent's model
thread does, then queried at states from the set. Printed per row:
- query: microseconds per ``model.query(s, a)`` of the full factored forest (5 trees for
  each feature, the reward and the termination);
- update: amortised microseconds per experience (rebuilds included) and the worst single one;
- memory: bytes the model holds, scaled to 10,000 experiences;
- sklearn: the same queries answered by scikit-learn trees of the same count (one
  single-sample ``predict`` per tree), and one batch refit of all those trees per new
  experience; the ratios are sklearn / ours.
Prints figures only; asserts nothing.

    python tests/bench/model_bench.py --sizes 100 1000 10000
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from sklearn.tree import DecisionTreeClassifier, DecisionTreeRegressor

from rl_agent.models.factored import FactoredModel
from rl_common import Experience
from rl_env import make


def experiences(name: str, n: int, seed: int) -> tuple[object, list[Experience]]:
    """Return the domain's description and ``n`` experiences of a uniformly random policy."""
    env = make(name, seed=seed)
    rng = np.random.default_rng(seed)
    out = []
    steps = 0
    while len(out) < n:
        state = env.sensation()
        action = int(rng.integers(env.num_actions))
        reward = env.apply(action)
        out.append(Experience(state, action, reward, env.sensation(), env.terminal()))
        steps += 1
        if env.terminal() or steps % 100 == 0:
            env.reset()
    return env.description, out


def bench_ours(desc, exps, learner: str, queries: int) -> dict[str, float]:
    """Train incrementally, then time queries; return the figures."""
    warm = FactoredModel(desc, learner=learner, n_trees=5, seed=1)  # compile (or load) first
    for e in exps[:20]:
        warm.update([e])
        warm.query(e.state, e.action)
    model = FactoredModel(desc, learner=learner, n_trees=5, seed=0)
    worst = 0.0
    start = time.perf_counter()
    for e in exps:
        t0 = time.perf_counter()
        model.update([e])
        worst = max(worst, time.perf_counter() - t0)
    total = time.perf_counter() - start
    rng = np.random.default_rng(1)
    picks = rng.integers(len(exps), size=queries)
    actions = rng.integers(desc.num_actions, size=queries)
    for i in range(min(50, queries)):  # warm-up
        model.query(exps[picks[i]].state, int(actions[i]))
    t0 = time.perf_counter()
    for i in range(queries):
        model.query(exps[picks[i]].state, int(actions[i]))
    query = (time.perf_counter() - t0) / queries
    return {
        "query_us": query * 1e6,
        "update_us": total / len(exps) * 1e6,
        "worst_ms": worst * 1e3,
        "bytes_per_10k": model.nbytes * 10_000 / len(exps),
    }


def bench_sklearn(desc, exps, discrete: bool, queries: int) -> dict[str, float]:
    """The same work with scikit-learn: single-sample predicts, one batch refit per step."""
    n_outputs = desc.num_states + 1 + int(desc.episodic)
    n_trees = 5 * n_outputs
    X = np.array([np.concatenate([e.state, np.eye(desc.num_actions)[e.action]]) for e in exps])
    targets = [
        np.array([e.next_state[i] - e.state[i] for e in exps]) for i in range(desc.num_states)
    ]
    targets.append(np.array([e.reward for e in exps]))
    if desc.episodic:
        targets.append(np.array([float(e.terminal) for e in exps]))
    cls = DecisionTreeClassifier if discrete else DecisionTreeRegressor
    trees = []
    t0 = time.perf_counter()
    for i in range(n_trees):
        y = targets[i % n_outputs]
        trees.append(cls(random_state=i).fit(X, y.astype(str) if discrete else y))
    refit = time.perf_counter() - t0  # what one new experience costs a batch learner
    rng = np.random.default_rng(1)
    rows = X[rng.integers(len(X), size=queries)]
    t0 = time.perf_counter()
    for row in rows:
        sample = row[None, :]
        for tree in trees:
            tree.predict(sample)
    query = (time.perf_counter() - t0) / queries
    return {"query_us": query * 1e6, "refit_us": refit * 1e6}


def main() -> None:
    """Run every domain and size; print one row each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    parser.add_argument("--queries", type=int, default=2000)
    parser.add_argument("--domains", nargs="+", default=["fuelworld", "car2to7"],
                        choices=["fuelworld", "car2to7"])
    args = parser.parse_args()
    cases = [c for c in [("fuelworld", "c45", True), ("car2to7", "m5", False)]
             if c[0] in args.domains]
    print(
        f"{'domain':10} {'model':5} {'n':>6} {'query us':>9} {'update us':>10} "
        f"{'worst ms':>9} {'MB/10k':>7} {'skl query':>10} {'x':>6} {'skl refit':>10} {'x':>7}"
    )
    for name, learner, discrete in cases:
        for n in args.sizes:
            desc, exps = experiences(name, n, seed=0)
            ours = bench_ours(desc, exps, learner, args.queries)
            skl = bench_sklearn(desc, exps, discrete, min(args.queries, 300))
            print(
                f"{name:10} {learner:5} {n:6d} {ours['query_us']:9.1f} {ours['update_us']:10.1f} "
                f"{ours['worst_ms']:9.1f} {ours['bytes_per_10k'] / 1e6:7.2f} "
                f"{skl['query_us']:10.1f} {skl['query_us'] / ours['query_us']:6.1f} "
                f"{skl['refit_us']:10.0f} {skl['refit_us'] / ours['update_us']:7.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
