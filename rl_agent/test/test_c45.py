import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.tree import DecisionTreeClassifier

from rl_agent.models.c45 import HIST_CLASSES, C45Tree
from rl_agent.models.flat_tree import FlatTree, tree_change
from rl_agent.models.model import Change


def taxi_arrays(sweep):
    """``sweep``'s transitions as inputs (state + one-hot action) and next states."""
    experiences = sweep[1]
    inputs = [np.concatenate([e.state, np.eye(6)[e.action]]) for e in experiences]
    return np.array(inputs), np.array([e.next_state for e in experiences])


def noisy_task(n, rng, noise=0.2):
    """Discrete inputs in 0..4; the class depends on two of them, flipped with prob noise."""
    X = rng.integers(0, 5, size=(n, 4)).astype(float)
    clean = np.where(X[:, 0] == 2, 2.0, (X[:, 1] <= 1).astype(float))
    noisy = np.where(rng.random(n) < noise, rng.integers(0, 3, n).astype(float), clean)
    return X, clean, noisy


def predict_mode(tree, X):
    out = []
    for x in X:
        values, probs = tree.predict(x)
        out.append(values[np.argmax(probs)])
    return np.array(out)


def arrays(tree):
    t = tree.tree
    return [t.feature, t.threshold, t.equal, t.left, t.right, t.leaf, t.leaf_n, t.start,
            t.values, t.counts]


def test_learns_deterministic_taxi_exactly(sweep):
    X, nexts = taxi_arrays(sweep)
    order = np.random.default_rng(0).permutation(len(X))
    for feature in range(4):
        y = nexts[:, feature] - X[:, feature]
        tree = C45Tree(10, seed=feature)
        for i in order[:300]:  # one at a time (build on error), then in batches
            tree.add(X[i], y[i])
        for chunk in np.array_split(order[300:], 9):
            tree.add_batch(X[chunk], y[chunk])
        for x, target in zip(X, y, strict=True):
            values, probs = tree.predict(x)
            assert values.tolist() == [target] and probs.tolist() == [1.0]
        assert tree.tree.leaf_n.sum() == len(X)


def test_build_on_error_skips_rebuilds_of_known_examples(sweep):
    X, nexts = taxi_arrays(sweep)
    y = nexts[:, 0] - X[:, 0]
    tree = C45Tree(10, seed=0)
    for x, target in zip(X, y, strict=True):
        tree.add(x, target)
    rebuilds, structure = tree.rebuilds, tree.tree.feature.copy()
    assert 1 < rebuilds < len(X) // 10
    for x, target in zip(X[:500], y[:500], strict=True):
        assert tree.add(x, target) == Change.NONE  # counts grow, predictions stay
    assert tree.rebuilds == rebuilds
    np.testing.assert_array_equal(tree.tree.feature, structure)
    assert tree.leaf_count(X[0]) >= 2
    assert tree.add(X[0], y[0] + 7.0) == Change.OUTCOMES  # a contradiction rebuilds
    assert tree.rebuilds == rebuilds + 1
    values, probs = tree.predict(X[0])
    assert y[0] + 7.0 in values.tolist()


def test_equal_split_chosen_for_a_single_value():
    X = np.repeat(np.arange(5.0), 4)[:, None]
    y = (X[:, 0] == 2).astype(float)
    tree = C45Tree(1, seed=0)
    tree.add_batch(X, y)
    t = tree.tree
    assert (t.feature[0], t.threshold[0], t.equal[0]) == (0, 2.0, 1)
    assert t.n_leaves == 2
    cuts_only = C45Tree(1, seed=0, equal_splits=False)
    cuts_only.add_batch(X, y)
    assert cuts_only.tree.n_leaves == 3 and not cuts_only.tree.equal.any()
    for x, target in zip(X, y, strict=True):
        assert tree.predict(x)[0].tolist() == [target]
        assert cuts_only.predict(x)[0].tolist() == [target]


def test_cut_split_chosen_for_a_threshold():
    X = np.arange(10.0)[:, None]
    y = (X[:, 0] > 6).astype(float)
    tree = C45Tree(1, seed=0)
    tree.add_batch(X, y)
    t = tree.tree
    assert (t.feature[0], t.threshold[0], t.equal[0], t.n_leaves) == (0, 6.0, 0, 2)


def test_criterion_is_gain_ratio_not_gain():
    # Input 0 has the larger information gain (0.086 vs 0.055), input 1 the larger gain
    # ratio (0.168 vs 0.125) because it splits off a single example.
    y = np.array([1, 1, 1, 1, 0, 0, 0, 0, 1, 1], dtype=float)
    X = np.stack([np.arange(10) >= 5, np.arange(10) >= 1], axis=1).astype(float)
    tree = C45Tree(2, seed=0)
    tree.add_batch(X, y)
    assert (tree.tree.feature[0], tree.tree.threshold[0]) == (1, 0.0)


def test_ties_broken_at_random_or_by_scan_order():
    X = np.repeat(np.arange(4.0), 3)[:, None].repeat(2, axis=1)  # two identical inputs
    y = (X[:, 0] >= 2).astype(float)
    roots = set()
    for seed in range(12):
        tree = C45Tree(2, seed=seed)
        tree.add_batch(X, y)
        roots.add(int(tree.tree.feature[0]))
        first = C45Tree(2, seed=seed, tie_margin=0.0)
        first.add_batch(X, y)
        assert first.tree.feature[0] == 0
    assert roots == {0, 1}


def test_rebuild_threshold_is_three_quarters():
    tree = C45Tree(1, seed=0)
    tree.add_batch(np.zeros((4, 1)), np.array([1.0, 1.0, 1.0, 2.0]))  # one mixed leaf
    assert tree.rebuilds == 1
    tree.add(np.zeros(1), 1.0)  # 3 of 4 agree: no rebuild, counts grow
    assert tree.rebuilds == 1
    np.testing.assert_array_equal(tree.predict(np.zeros(1))[1], [0.8, 0.2])
    tree.add(np.zeros(1), 2.0)  # 1 of 5 agree: rebuild
    assert tree.rebuilds == 2 and tree.leaf_count(np.zeros(1)) == 6


def test_feat_pct_changes_trees_but_they_stay_valid():
    rng = np.random.default_rng(3)
    X, _, y = noisy_task(400, rng)
    plain = C45Tree(4, seed=0)
    plain.add_batch(X, y)
    differ = 0
    for seed in range(5):
        tree = C45Tree(4, feat_pct=0.5, seed=seed)
        tree.add_batch(X, y)
        t = tree.tree
        differ += t.n_nodes != plain.tree.n_nodes or not np.array_equal(
            t.threshold, plain.tree.threshold
        )
        assert t.leaf_n.sum() == len(X) and t.counts.sum() == len(X)
        for x, target in zip(X, y, strict=True):
            values, probs = tree.predict(x)
            assert target in values.tolist()
            assert (probs > 0).all() and np.isclose(probs.sum(), 1.0)
    assert differ >= 4


def test_same_seed_same_tree():
    X, _, y = noisy_task(300, np.random.default_rng(4))
    a, b = C45Tree(4, feat_pct=0.2, seed=9), C45Tree(4, feat_pct=0.2, seed=9)
    for x, target in zip(X, y, strict=True):
        a.add(x, target)
        b.add(x, target)
    for u, v in zip(arrays(a), arrays(b), strict=True):
        np.testing.assert_array_equal(u, v)


def subtree(tree, node):
    """The subtree of ``node`` as a nested tuple of tests and leaf distributions."""
    t = tree.tree
    if t.feature[node] < 0:
        j = t.leaf[node]
        lo, hi = t.start[j], t.start[j + 1]
        return (int(t.leaf_n[j]), t.values[lo:hi].tolist(), t.counts[lo:hi].tolist())
    return (int(t.feature[node]), float(t.threshold[node]), int(t.equal[node]),
            subtree(tree, t.left[node]), subtree(tree, t.right[node]))


def goes_left(t, node, x):
    value = x[t.feature[node]]
    return value == t.threshold[node] if t.equal[node] else value <= t.threshold[node]


@pytest.mark.parametrize("feat_pct", [0.0, 0.2])
def test_rebuild_keeps_the_subtrees_off_the_mispredicted_path(feat_pct):
    # The release's rule: a rebuild walks the new example's path; while a node's split
    # stays, the child off the path is kept as it was, with the examples it absorbed
    # (a rebuild of everything re-split such children).
    X, _, y = noisy_task(600, np.random.default_rng(5), noise=0.3)
    tree = C45Tree(4, seed=0, feat_pct=feat_pct)
    kept = 0
    for x, target in zip(X, y, strict=True):
        before = tree.tree
        rebuilds = tree.rebuilds
        tree.add(x, target)
        if tree.rebuilds == rebuilds or before.n_nodes == 1:
            continue
        old = C45Tree.__new__(C45Tree)
        old.tree = before
        a = b = 0
        while before.feature[a] >= 0 and tree.tree.feature[b] >= 0 and (
            before.feature[a], before.threshold[a], before.equal[a]
        ) == (tree.tree.feature[b], tree.tree.threshold[b], tree.tree.equal[b]):
            if goes_left(before, a, x):
                assert subtree(old, before.right[a]) == subtree(tree, tree.tree.right[b])
                a, b = before.left[a], tree.tree.left[b]
            else:
                assert subtree(old, before.left[a]) == subtree(tree, tree.tree.left[b])
                a, b = before.right[a], tree.tree.right[b]
            kept += 1
    assert kept > 200


def test_path_rebuilds_learn_as_well_as_full_rebuilds_and_search_less():
    rng = np.random.default_rng(5)
    X, _, y = noisy_task(800, rng, noise=0.3)
    X_test, clean_test, _ = noisy_task(2000, rng)
    accuracy, searches = {}, {}
    for partial in (True, False):
        trees = [C45Tree(4, seed=s, feat_pct=0.2, partial_rebuild=partial) for s in range(3)]
        for tree in trees:
            for x, target in zip(X, y, strict=True):
                tree.add(x, target)
        accuracy[partial] = np.mean([np.mean(predict_mode(t, X_test) == clean_test)
                                     for t in trees])
        searches[partial] = sum(t.split_searches for t in trees)
    assert accuracy[True] > accuracy[False] - 0.03
    assert searches[True] < 0.3 * searches[False]


def test_accuracy_close_to_sklearn():
    rng = np.random.default_rng(6)
    X, _, y = noisy_task(1000, rng)
    X_test, clean_test, _ = noisy_task(2000, rng)
    ours_acc = []
    for seed in range(3):
        tree = C45Tree(4, seed=seed)
        tree.add_batch(X, y)
        ours_acc.append(np.mean(predict_mode(tree, X_test) == clean_test))
    sk = DecisionTreeClassifier(criterion="entropy", random_state=0).fit(X, y)
    sk_acc = np.mean(sk.predict(X_test) == clean_test)
    assert np.mean(ours_acc) > sk_acc - 0.03
    assert np.mean(ours_acc) > 0.8


def test_copy_is_independent():
    X, _, y = noisy_task(200, np.random.default_rng(7))
    tree = C45Tree(4, seed=0)
    tree.add_batch(X[:100], y[:100])
    before = [tree.predict(x) for x in X]
    clone = tree.copy()
    clone.add_batch(X[100:], 2.0 - y[100:])
    clone.add(X[0], 9.0)
    for x, (values, probs) in zip(X, before, strict=True):
        v, p = tree.predict(x)
        np.testing.assert_array_equal(v, values)
        np.testing.assert_array_equal(p, probs)
    assert clone.n_examples == 201 and tree.n_examples == 100


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 3), st.integers(0, 3), st.integers(-2, 2)),
        min_size=1,
        max_size=40,
    ),
    st.integers(0, 2**16),
)
def test_predictions_are_distributions_over_seen_outputs(rows, seed):
    data = np.array(rows, dtype=float)
    tree = C45Tree(2, feat_pct=0.3, seed=seed)
    for row in data:
        tree.add(row[:2], row[2])
    for row in data:
        values, probs = tree.predict(row[:2])
        assert row[2] in values.tolist()
        assert (probs > 0).all() and np.isclose(probs.sum(), 1.0)
        assert np.all(np.diff(values) > 0)
    assert tree.tree.leaf_n.sum() == len(data)


def test_empty_tree_and_bad_inputs():
    tree = C45Tree(3, seed=0)
    values, probs = tree.predict(np.zeros(3))
    assert values.size == 0 and probs.size == 0 and tree.leaf_count(np.zeros(3)) == 0
    assert not tree.add_batch(np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError):
        tree.add(np.zeros(2), 1.0)
    with pytest.raises(ValueError):
        tree.add(np.array([0.0, np.nan, 1.0]), 1.0)
    with pytest.raises(ValueError):
        tree.add(np.zeros(3), np.inf)
    tree.add(np.zeros(3), 1.0)
    with pytest.raises(ValueError):
        tree.predict(np.zeros(4))
    with pytest.raises(ValueError):
        tree.predict(np.array([0.0, np.nan, 1.0]))
    with pytest.raises(ValueError):
        C45Tree(3, tie_margin=-1.0)
    assert tree.predict(np.ones(3))[0].tolist() == [1.0]


def test_change_reported_only_when_a_prediction_moves():
    X = np.array([[float(i % 10), 0.0] for i in range(200)])
    tree = C45Tree(2, seed=0)
    assert tree.add_batch(X, (X[:, 0] > 4).astype(float)) == Change.OUTCOMES
    assert tree.add(np.array([9.0, 0.0]), 1.0) == Change.NONE  # absorbed in a pure leaf
    assert tree.add(np.array([9.0, 0.0]), 0.0) == Change.OUTCOMES  # mispredicted
    mixed = C45Tree(2, seed=0)
    mixed.add_batch(np.zeros((10, 2)), np.array([1.0] * 8 + [0.0] * 2))
    assert mixed.rebuilds == 1
    assert mixed.add(np.zeros(2), 1.0) == Change.OUTCOMES  # absorbed: 0.8 -> 0.82
    assert mixed.rebuilds == 1


def test_small_moves_add_up_until_reported():
    tree = C45Tree(1, seed=0)
    tree.add_batch(np.zeros((2000, 1)), np.ones(2000))
    # each 0 is mispredicted: a rebuild, but the leaf moves by 1/2001, then 2/2002 in all
    assert tree.add(np.zeros(1), 0.0) == Change.NONE
    assert tree.add(np.zeros(1), 0.0) == Change.NONE
    assert tree.rebuilds == 3
    assert tree.add(np.zeros(1), 0.0) == Change.OUTCOMES  # 3/2003 > 1e-3 since reported
    assert tree.add(np.zeros(1), 0.0) == Change.NONE  # 4/2004 - 3/2003 < 1e-3


def leaf_tree(*leaves, feature=-1, threshold=0.0, equal=0):
    """A discrete tree: one leaf, or a split of ``feature`` into two leaves (value: count)."""
    start = np.cumsum([0] + [len(leaf) for leaf in leaves])
    values = np.array([v for leaf in leaves for v in leaf], dtype=float)
    counts = np.array([c for leaf in leaves for c in leaf.values()], dtype=float)
    leaf_n = np.array([sum(leaf.values()) for leaf in leaves])
    if feature < 0:
        return FlatTree(leaf_n=leaf_n, start=start, values=values, counts=counts)
    return FlatTree(
        feature=np.array([feature, -1, -1]), threshold=np.array([threshold, 0.0, 0.0]),
        equal=np.array([equal, 0, 0], dtype=np.int8), left=np.array([1, -1, -1]),
        right=np.array([2, -1, -1]), leaf=np.array([-1, 0, 1]), leaf_n=leaf_n, start=start,
        values=values, counts=counts,
    )


def test_trees_compared_as_functions_whatever_their_shapes():
    kw = {"linear": False, "lo": np.full(1, -np.inf), "hi": np.full(1, np.inf), "tol": 1e-3,
          "count_cap": 0}
    one = leaf_tree({1.0: 5})
    assert tree_change(leaf_tree({1.0: 2}, {1.0: 3}, feature=0, threshold=3.0), one,
                       **kw) == Change.NONE
    assert tree_change(leaf_tree({1.0: 2}, {2.0: 3}, feature=0, threshold=3.0), one,
                       **kw) == Change.OUTCOMES
    # x == 3 -> {2} differs from x <= 3 -> {2} (at x = 2.5), and from itself nowhere
    eq = leaf_tree({2.0: 1}, {1.0: 4}, feature=0, threshold=3.0, equal=1)
    le = leaf_tree({2.0: 1}, {1.0: 4}, feature=0, threshold=3.0)
    assert tree_change(eq, le, **kw) == Change.OUTCOMES
    assert tree_change(eq, eq, **kw) == Change.NONE
    # leaf counts count only below the cap
    assert tree_change(leaf_tree({1.0: 2}, {1.0: 3}, feature=0, threshold=3.0), one,
                       **{**kw, "count_cap": 10}) == Change.CONFIDENCE
    assert tree_change(leaf_tree({1.0: 12}, {1.0: 13}, feature=0, threshold=3.0),
                       leaf_tree({1.0: 25}), **{**kw, "count_cap": 10}) == Change.NONE
    # with threshold, only whether a count reaches the cap (a forest's known flag): 2 and 3
    # against 5 are all below 6; 6 against 5 is not
    known = {**kw, "count_cap": 6, "threshold": True}
    assert tree_change(leaf_tree({1.0: 2}, {1.0: 3}, feature=0, threshold=3.0), one,
                       **known) == Change.NONE
    assert tree_change(leaf_tree({1.0: 2}, {1.0: 6}, feature=0, threshold=3.0), one,
                       **known) == Change.CONFIDENCE


@pytest.mark.parametrize("seed", range(2))
def test_no_change_reported_means_no_prediction_moved(seed):
    # successive trees of a noisy task, compared at the inputs, between them and beyond
    rng = np.random.default_rng(seed)
    X, _, y = noisy_task(400, rng)
    tree = C45Tree(4, feat_pct=0.2, seed=seed)
    tree.add_batch(X[:20], y[:20])
    seen = X[::2]
    probes = np.vstack([seen, seen + 0.5, seen - 0.5, rng.uniform(-1, 6, size=(100, 4))])
    reference = [dict(zip(*tree.predict(x), strict=True)) for x in probes]
    quiet = 0
    for x, target in zip(X[20:], y[20:], strict=True):
        change = tree.add(x, target)
        now = [dict(zip(*tree.predict(p), strict=True)) for p in probes]
        moved = max(abs(a.get(v, 0.0) - b.get(v, 0.0)) for a, b in zip(now, reference,
                                                                          strict=True)
                    for v in set(a) | set(b))
        if change:
            reference = now
        else:
            quiet += 1
            assert moved <= 1e-3
    assert quiet > 100


def reference_root_ratios(X, y, equal_splits=True):
    """Every root split candidate's gain ratio by a plain scan: {(input, value, is_eq): ratio}."""
    from rl_agent.models.c45 import entropy, gain_ratio

    _, cls = np.unique(y, return_inverse=True)
    n, n_classes = len(y), cls.max() + 1
    total = np.bincount(cls, minlength=n_classes)
    info_all = entropy(total, n)
    ratios = {}
    for dim in range(X.shape[1]):
        values = np.unique(X[:, dim])
        for i, v in enumerate(values[:-1]):
            below = np.bincount(cls[X[:, dim] <= v], minlength=n_classes)
            ratios[dim, v, 0] = gain_ratio(below, int(below.sum()), total, n, info_all)
            if equal_splits and i > 0:
                group = np.bincount(cls[X[:, dim] == v], minlength=n_classes)
                ratios[dim, v, 1] = gain_ratio(group, int(group.sum()), total, n, info_all)
    return ratios


@pytest.mark.parametrize("continuous_y", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_root_split_matches_a_plain_scan_on_mixed_inputs(seed, continuous_y):
    # Inputs of every kind the split search numbers differently: continuous values, integers
    # in a wide range, small integers with negatives, one-hot columns.
    rng = np.random.default_rng(seed)
    n = 150
    X = np.column_stack([
        rng.normal(size=n),
        rng.integers(-10**6, 10**6, n).astype(float),
        rng.integers(-3, 4, n).astype(float),
        rng.integers(0, 2, n).astype(float),
    ])
    y = (X[:, 0] + 0.5 * X[:, 2] > 0).astype(float) + (rng.random(n) < 0.2)
    if continuous_y:  # every output its own class: the sorted search, not the histograms
        y = y + 0.01 * rng.random(n)
        assert np.unique(y).size > HIST_CLASSES
    tree = C45Tree(4, tie_margin=0.0, partial_rebuild=False)
    tree.add_batch(X, y)
    ratios = reference_root_ratios(X, y)
    best = max(ratios.values())
    assert best >= 1e-4
    root = (int(tree.tree.feature[0]), float(tree.tree.threshold[0]), int(tree.tree.equal[0]))
    # a best candidate (mathematically equal ratios may differ in their last bits)
    assert ratios[root] >= best - 1e-12


def test_continuous_outputs_build_in_linear_memory():
    # 12,000 examples whose outputs are all distinct (a continuous feature's changes, as
    # texplore's default C4.5 trees see them on Mountain Car): histograms per (input value,
    # class) would need 12,000 x 3 x 12,000 counts (3.5 GB); the sorted search needs O(n).
    code = """
import numpy as np
from rl_agent.models.c45 import C45Tree
def hwm():
    with open('/proc/self/status') as f:
        return next(int(l.split()[1]) for l in f if l.startswith('VmHWM')) / 1024
rng = np.random.default_rng(0)
n = 12000
X = np.column_stack([rng.uniform(-1.2, 0.6, n), rng.uniform(-0.07, 0.07, n),
                     rng.integers(0, 3, n)])
y = X[:, 1] - 0.0025 * np.cos(3 * X[:, 0])
C45Tree(3, seed=0).add_batch(X[:50], y[:50])  # compiled before the peak is read
before = hwm()
tree = C45Tree(3, seed=0, partial_rebuild=False)
tree.add_batch(X, y)
assert tree.tree.leaf_n.size > 1000
print(hwm() - before)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=600)
    assert float(out.stdout) < 100  # MB


def test_outputs_within_the_resolution_are_one_class():
    # A continuous output (Mountain Car's velocity change): without a resolution every
    # example is a class of its own that no leaf predicts, and nearly every one rebuilds.
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.uniform(-1.2, 0.6, 1500), rng.uniform(-0.07, 0.07, 1500),
                         rng.integers(0, 3, 1500)])
    y = 0.001 * (X[:, 2] - 1) - 0.0025 * np.cos(3 * X[:, 0])
    exact = C45Tree(3, seed=0)
    coarse = C45Tree(3, seed=0, resolution=0.0005)
    for x, target in zip(X, y, strict=True):
        exact.add(x, target)
        coarse.add(x, target)
    assert exact.rebuilds > 0.9 * len(X)
    assert coarse.rebuilds < 0.5 * exact.rebuilds
    outputs = np.unique(coarse.tree.values)
    assert np.diff(outputs).min() > 0.00025  # classes are half a resolution apart at least
    for x in X[:200]:  # every output is a seen value ...
        values, _ = coarse.predict(x)
        assert np.isin(values, y).all()
    snapped = coarse.data.y  # ... and each example's is its class's, within half of it
    assert np.abs(snapped - y).max() <= 0.00025 + 1e-12
    assert np.unique(snapped).size < 0.1 * len(y)
    with pytest.raises(ValueError, match="resolution"):
        C45Tree(3, resolution=-1.0)
