"""Benchmark: the factored forest model's costs, and how often it reports a change.

Three parts (prints figures only; asserts nothing):

``random`` (default): for each domain (Fuel World with C4.5 forests, car velocity 2 -> 7
with M5 forests) and each experience-set size, the model is trained one experience at a
time, as the agent's model thread does, then queried at states from the set. Per row:
- query: microseconds per ``model.query(s, a)`` of the full factored forest;
- update: amortised microseconds per experience (rebuilds and repacking included) and the
  worst single one;
- memory: bytes the model holds, scaled to 10,000 experiences;
- sklearn: the same queries answered by scikit-learn trees of the same count (one
  single-sample ``predict`` per tree), and one batch refit of all those trees per new
  experience; the ratios are sklearn / ours.

``texplore``: on texplore trajectories (5 C4.5 trees averaged; ``car2to5`` with M5 trees and
2 past actions), recorded once with a fixed number of UCT rollouts per action and cached
in ``--cache``, the model is trained step by step as the agent does:
- change table: the fraction of steps whose update reported a change (``Change.OUTCOMES``),
  against the fraction where some prediction of a fixed probe set actually moved (at all,
  and by more than the tolerance: 1e-3 of probability, or of the range of a feature, the
  reward or the termination), and the steps where nothing was reported but a probe moved
  by more than the tolerance since the last report (misses);
- costs at ``--sizes`` experiences: update (train + publish: repack) mean over the last
  200 steps before that size, a repack of every tree, and microseconds per query: compiled
  ``query_packed`` in a compiled loop (as the planner calls it; with and without a
  scratch), ``query_packed`` from Python, and the public ``FactoredModel.query``.

``gil``: how long the model's training holds the GIL. The model is trained step by step on
a texplore trajectory (as ``texplore``, from ``--cache``) while a ticker thread asks to wake
every millisecond; the ticker's lateness (wake time minus the time it asked for) is printed
at its median, 99th percentile and maximum, with training and without (the ticker alone),
and the mean update. A Python-heavy update keeps the ticker waiting up to the interpreter's
switch interval (5 ms); compiled code that releases the GIL does not.

``c45``: one C4.5 tree at 1000 examples of a noisy task: microseconds per predict and per
add; then full builds on Mountain Car-like data whose outputs are all distinct (as a
continuous feature's changes are for the texplore default, C4.5): CPU ms per build and the
process's peak RSS after it.

    python tests/bench/model_bench.py random --sizes 100 1000 10000
    python tests/bench/model_bench.py texplore --steps 2000 --rollouts 30 --cache /tmp/traj
    python tests/bench/model_bench.py gil --steps 2000 --rollouts 30 --cache /tmp/traj
    python tests/bench/model_bench.py c45
"""

from __future__ import annotations

import argparse
import pickle
import threading
import time
from pathlib import Path

import numba
import numpy as np
from planner_bench import peak_rss_mb  # a sibling script (tests/bench is on sys.path)
from sklearn.tree import DecisionTreeClassifier, DecisionTreeRegressor

from rl_agent import make_agent
from rl_agent.models.c45 import C45Tree
from rl_agent.models.factored import FactoredModel
from rl_agent.models.model import TOLERANCE, Change, Prediction
from rl_agent.models.packed import new_scratch, pack, query_packed
from rl_common import Experience
from rl_env import make
from rl_env.registry import spec

#: (domain, agent's model option, factored learner, past actions, planner bins)
TEXPLORE_CASES = {
    "fuelworld": ("c45tree", "c45", 0, False),
    "car2to7": ("c45tree", "c45", 0, True),
    "taxi": ("c45tree", "c45", 0, False),
    "car2to5": ("m5tree", "m5", 2, True),
}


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
        model.packed  # noqa: B018 (publish, as the planner asks for it)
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


def run_random(args: argparse.Namespace) -> None:
    """Run every domain and size of the random-policy part; print one row each."""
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


# --- texplore trajectories --------------------------------------------------------------


def record(name: str, steps: int, rollouts: int, seed: int = 0):
    """Run texplore for ``steps`` steps; return the description and (experience, history)s."""
    model, _, history, bins = TEXPLORE_CASES[name]
    env = make(name, seed=seed)
    options = {"rollouts": rollouts, "model": model, "history": history}
    if bins:
        options["bins"] = ",".join(str(b) for b in env.planner_bins)
    agent = make_agent("texplore", env.description, seed=seed + 1, **options)
    agent.seed_with(env.seed_experiences())
    cap, total = spec(name).max_steps, 0
    while total < steps:
        env.reset()
        action = agent.first_action(env.sensation())
        taken = 0
        while total < steps:
            reward = env.apply(action)
            taken += 1
            total += 1
            if env.terminal():
                agent.last_action(reward)
                break
            if taken == cap:
                agent.next_action(reward, env.sensation())
                break
            action = agent.next_action(reward, env.sensation())
    log = list(agent._log)  # noqa: SLF001 (the agent's record of what it learnt from)
    agent.close()
    return env.description, log


def trajectory(name: str, steps: int, rollouts: int, cache: Path | None):
    """Return a recorded texplore trajectory, from ``cache`` when it holds one."""
    path = cache / f"{name}-{steps}-{rollouts}.pkl" if cache else None
    if path is not None and path.exists():
        return pickle.loads(path.read_bytes())
    start = time.process_time()
    recorded = record(name, steps, rollouts)
    print(f"# recorded {name}: {len(recorded[1])} steps, {time.process_time() - start:.0f} s",
          flush=True)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(recorded))
    return recorded


def probes(desc, log, n_states: int) -> list[tuple[np.ndarray, int, tuple[int, ...]]]:
    """Return (state, action, history) probes: distinct visited states x every action."""
    seen: dict[tuple, tuple[np.ndarray, tuple[int, ...]]] = {}
    for e, h in log:
        seen.setdefault((*e.state.tolist(), *h), (e.state, tuple(h)))
    picks = list(seen.values())
    order = np.random.default_rng(0).permutation(len(picks))[:n_states]
    return [(picks[i][0], a, picks[i][1]) for i in order for a in range(desc.num_actions)]


def distance(p: Prediction, q: Prediction, ranges: np.ndarray, reward_range: float) -> float:
    """Return how far two predictions are apart, in tolerance units (probability, range).

    The reward, termination and confidence, and the next-state distribution: the largest
    probability difference when both have the same next states, else, when both have as
    many (sorted), the largest move of a state (relative to each feature's range) or
    probability; 1 when they have different numbers of next states.
    """
    gap = max(abs(p.reward - q.reward) / reward_range, abs(p.terminal - q.terminal),
              abs(p.confidence - q.confidence))
    if p.next_states.shape != q.next_states.shape:
        return 1.0
    a, b = np.lexsort(p.next_states.T[::-1]), np.lexsort(q.next_states.T[::-1])
    move = np.abs(p.next_states[a] - q.next_states[b]) / ranges
    return max(gap, float(move.max(initial=0.0)), float(np.abs(p.probs[a] - q.probs[b]).max()))


def change_table(name: str, desc, log, n_states: int) -> dict[str, float]:
    """Replay the trajectory; return the fractions of steps reported and actually changed."""
    _, learner, history, _ = TEXPLORE_CASES[name]
    model = FactoredModel(desc, learner=learner, n_trees=5, history=history, seed=0)
    probe = probes(desc, log, n_states)
    ranges = np.maximum(desc.max_state - desc.min_state, 1e-12)
    reward_range = max(desc.reward_range, 1e-12)

    def ask() -> list[Prediction]:
        return [model.query(s, a, h) for s, a, h in probe]

    model.update([log[0][0]], [log[0][1]])
    before = reference = ask()
    counts = dict.fromkeys(("reported", "moved", "beyond", "false", "missed"), 0)
    for e, h in log[1:]:
        change = model.update([e], [h])
        now = ask()
        gaps = [distance(p, q, ranges, reward_range) for p, q in zip(now, before, strict=True)]
        moved = max(gaps) > 0
        counts["reported"] += bool(change & Change.OUTCOMES)
        counts["moved"] += moved
        counts["beyond"] += max(gaps) > TOLERANCE
        counts["false"] += bool(change) and not moved
        if change:
            reference = now
        else:
            drift = max(distance(p, q, ranges, reward_range)
                        for p, q in zip(now, reference, strict=True))
            counts["missed"] += drift > TOLERANCE
        before = now
    steps = len(log) - 1
    return {k: v / steps for k, v in counts.items()} | {"probes": len(probe), "steps": steps}


@numba.njit
def _loop(P, X, reps, S):  # noqa: N803
    """Query every input of ``X`` ``reps`` times in compiled code (with a scratch)."""
    acc = 0.0
    for _ in range(reps):
        for i in range(X.shape[0]):
            states, probs, reward, terminal, confidence = query_packed(P, X[i], S)
            acc += reward + probs.size
    return acc


@numba.njit
def _loop_bare(P, X, reps):  # noqa: N803
    """Query every input of ``X`` ``reps`` times in compiled code (no scratch)."""
    acc = 0.0
    for _ in range(reps):
        for i in range(X.shape[0]):
            states, probs, reward, terminal, confidence = query_packed(P, X[i])
            acc += reward + probs.size
    return acc


def best_of(fn, repeats: int = 5) -> float:
    """Return the least CPU time of ``repeats`` calls of ``fn`` (the machine is shared)."""
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        fn()
        best = min(best, time.process_time() - start)
    return best


def costs(name: str, desc, log, sizes: list[int], n_states: int) -> list[dict[str, float]]:
    """Train step by step; at each size return the update, pack and query costs."""
    _, learner, history, _ = TEXPLORE_CASES[name]
    model = FactoredModel(desc, learner=learner, n_trees=5, history=history, seed=0)
    probe = probes(desc, log, n_states)
    steps: list[float] = []
    rows = []
    done = 0
    for size in sizes:
        for e, h in log[done:size]:
            start = time.process_time()
            model.update([e], [h])
            model.packed  # noqa: B018 (publish)
            steps.append(time.process_time() - start)
        done = size
        P = model.packed  # noqa: N806
        X = np.array([model.inputs(s, a, h) for s, a, h in probe])
        S = new_scratch(P)  # noqa: N806
        _loop(P, X[:2], 1, S)
        _loop_bare(P, X[:2], 1)
        n = len(X)
        compiled = best_of(lambda P=P, X=X, S=S: _loop(P, X, 3, S)) / (3 * n)  # noqa: N803
        bare = best_of(lambda P=P, X=X: _loop_bare(P, X, 3)) / (3 * n)  # noqa: N803
        python = best_of(lambda P=P, X=X: [query_packed(P, x) for x in X]) / n  # noqa: N803
        public = best_of(lambda: [model.query(s, a, h) for s, a, h in probe]) / n
        full = best_of(lambda: pack(model), 3)
        rows.append({
            "size": size,
            "update_ms": 1e3 * float(np.mean(steps[-200:])),
            "full_pack_ms": 1e3 * full,
            "compiled_us": 1e6 * compiled,
            "compiled_no_scratch_us": 1e6 * bare,
            "python_call_us": 1e6 * python,
            "public_us": 1e6 * public,
        })
    return rows


def run_texplore(args: argparse.Namespace) -> None:
    """Print the change table and the costs of every texplore case."""
    cache = Path(args.cache) if args.cache else None
    tables, all_costs = {}, {}
    for name in args.domains:
        desc, log = trajectory(name, args.steps, args.rollouts, cache)
        tables[name] = change_table(name, desc, log, args.probe_states)
        all_costs[name] = costs(name, desc, log, [s for s in args.sizes if s <= len(log)],
                                args.probe_states)
    print(f"\nchange table ({args.steps} texplore steps, {args.rollouts} rollouts per action)")
    print(f"{'domain':10} {'probes':>6} {'reported':>9} {'moved':>7} {'> tol':>7} "
          f"{'false':>7} {'missed':>7}")
    for name, t in tables.items():
        print(f"{name:10} {t['probes']:6d} {t['reported']:9.1%} {t['moved']:7.1%} "
              f"{t['beyond']:7.1%} {t['false']:7.1%} {t['missed']:7.1%}")
    print(f"\n{'domain':10} {'n':>5} {'update ms':>10} {'full pack':>10} {'compiled':>9} "
          f"{'no scratch':>10} {'py call':>8} {'public':>7} {'pub/comp':>8}")
    for name, rows in all_costs.items():
        for r in rows:
            print(f"{name:10} {r['size']:5d} {r['update_ms']:10.2f} {r['full_pack_ms']:10.2f} "
                  f"{r['compiled_us']:9.2f} {r['compiled_no_scratch_us']:10.2f} "
                  f"{r['python_call_us']:8.2f} {r['public_us']:7.2f} "
                  f"{r['public_us'] / r['compiled_us']:8.2f}")


def ticker_lateness(stop: threading.Event, out: list[float]) -> None:
    """Sleep 1 ms at a time until ``stop``; append each wake-up's lateness (seconds)."""
    while not stop.is_set():
        due = time.perf_counter() + 0.001
        time.sleep(0.001)
        out.append(time.perf_counter() - due)


def gil_row(name: str, desc, log, train: bool) -> dict[str, float]:
    """Train on ``log`` (or sleep as long) beside a 1 kHz ticker; return its lateness."""
    _, learner, history, _ = TEXPLORE_CASES[name]
    model = FactoredModel(desc, learner=learner, n_trees=5, history=history, seed=0)
    lateness: list[float] = []
    stop = threading.Event()
    ticker = threading.Thread(target=ticker_lateness, args=(stop, lateness), daemon=True)
    updates = []
    ticker.start()
    start = time.perf_counter()
    for e, h in log:
        if train:
            t0 = time.perf_counter()
            model.update([e], [h])
            model.packed  # noqa: B018 (publish)
            updates.append(time.perf_counter() - t0)
        elif time.perf_counter() - start > 5.0:
            break
        else:
            time.sleep(0.002)
    stop.set()
    ticker.join()
    late = np.array(lateness) * 1e3
    return {"p50": float(np.median(late)), "p99": float(np.percentile(late, 99)),
            "max": float(late.max()), "ticks": late.size,
            "update_ms": 1e3 * float(np.mean(updates)) if updates else 0.0}


def run_gil(args: argparse.Namespace) -> None:
    """Print the ticker's lateness beside training, per domain, and alone."""
    cache = Path(args.cache) if args.cache else None
    print(f"{'domain':10} {'training':8} {'ticks':>6} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'max ms':>7} {'update ms':>9}")
    for name in args.domains:
        desc, log = trajectory(name, args.steps, args.rollouts, cache)
        gil_row(name, desc, log[:50], True)  # compile (or load) first
        for train in (False, True):
            r = gil_row(name, desc, log, train)
            print(f"{name:10} {'yes' if train else 'no':8} {r['ticks']:6d} {r['p50']:7.3f} "
                  f"{r['p99']:7.3f} {r['max']:7.2f} {r['update_ms']:9.2f}", flush=True)


def run_c45(args: argparse.Namespace) -> None:
    """Time one C4.5 tree's predict and add at 1000 examples of a noisy task."""
    rng = np.random.default_rng(8)
    X = rng.integers(0, 5, size=(1100, 4)).astype(float)
    clean = np.where(X[:, 0] == 2, 2.0, (X[:, 1] <= 1).astype(float))
    y = np.where(rng.random(1100) < 0.2, rng.integers(0, 3, 1100).astype(float), clean)
    tree = C45Tree(4, seed=0)
    tree.add_batch(X[:1000], y[:1000])
    tree.predict(X[0])
    predict = best_of(lambda: [tree.predict(x) for x in X[:1000]]) / 1000
    start = time.process_time()
    rebuilds = tree.rebuilds
    for x, target in zip(X[1000:], y[1000:], strict=True):
        tree.add(x, target)
    add = (time.process_time() - start) / 100
    print(f"C45Tree at 1000 examples: predict {predict * 1e6:.1f} us, add {add * 1e6:.1f} us "
          f"({tree.rebuilds - rebuilds} rebuilds in 100 adds)")
    for n in (1000, 3000, 6000, 12000):
        X = np.column_stack([rng.uniform(-1.2, 0.6, n), rng.uniform(-0.07, 0.07, n),
                             rng.integers(0, 3, n)])
        y = X[:, 1] + 0.001 * (X[:, 2] - 1) - 0.0025 * np.cos(3 * X[:, 0])
        tree = C45Tree(3, seed=0, partial_rebuild=False)
        start = time.process_time()
        tree.add_batch(X, y)
        cpu = time.process_time() - start
        print(f"C45Tree full build, {n} examples, {np.unique(y).size} distinct outputs: "
              f"{cpu * 1e3:.0f} ms CPU, peak RSS {peak_rss_mb():.0f} MB")


def main() -> None:
    """Parse the part and its options, and run it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parts = parser.add_subparsers(dest="part")
    random_part = parts.add_parser("random", help="random-policy costs and scikit-learn")
    random_part.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000],
                             help="experience-set sizes to train to and measure at "
                                  "(default: %(default)s)")
    random_part.add_argument("--queries", type=int, default=2000,
                             help="queries timed per size (default: %(default)s)")
    random_part.add_argument("--domains", nargs="+", default=["fuelworld", "car2to7"],
                             choices=["fuelworld", "car2to7"],
                             help="domains to run (default: %(default)s)")
    recorded = argparse.ArgumentParser(add_help=False)  # the texplore trajectories' options
    recorded.add_argument("--steps", type=int, default=2000,
                          help="steps of each recorded trajectory (default: %(default)s)")
    recorded.add_argument("--rollouts", type=int, default=30,
                          help="UCT rollouts per action while recording (default: %(default)s)")
    recorded.add_argument("--cache", default="",
                          help="directory of recorded trajectories, written on the first run "
                               "and read after (default: none, record every time)")
    recorded.add_argument("--domains", nargs="+", default=list(TEXPLORE_CASES),
                          choices=list(TEXPLORE_CASES), help="domains to run (default: all)")
    tex = parts.add_parser("texplore", parents=[recorded],
                           help="change table and costs on texplore trajectories")
    tex.add_argument("--sizes", type=int, nargs="+", default=[300, 2000],
                     help="experience counts at which the costs are measured "
                          "(default: %(default)s)")
    tex.add_argument("--probe-states", type=int, default=150,
                     help="visited states whose predictions are probed after every update "
                          "(default: %(default)s)")
    parts.add_parser("gil", parents=[recorded],
                     help="a 1 kHz ticker's lateness while the model trains")
    parts.add_parser("c45", help="one C4.5 tree's predict and add")
    args = parser.parse_args()
    {"texplore": run_texplore, "c45": run_c45, "gil": run_gil}.get(args.part, run_random)(
        args if args.part else parser.parse_args(["random"])
    )


if __name__ == "__main__":
    main()
