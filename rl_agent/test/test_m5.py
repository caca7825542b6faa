from dataclasses import replace

import numpy as np
import pytest
from sklearn.tree import DecisionTreeRegressor

from rl_agent.models.flat_tree import FlatTree, tree_change
from rl_agent.models.linear_splits import LinearSplitsTree
from rl_agent.models.m5 import M5Tree, fit_linear
from rl_agent.models.model import Change
from rl_env.envs.carvelocity import CarVelocity


def piecewise(n, seed):
    rng = np.random.default_rng(seed)
    X = rng.random((n, 2))
    y = np.where(X[:, 0] < 0.5, 2 * X[:, 0], 3 - X[:, 0])
    return X, y


def predictions(tree, X):
    return np.array([tree.predict(x)[0][0] for x in X])


def test_piecewise_linear_beats_constant_leaf_tree():
    X, y = piecewise(300, 0)
    X_test, y_test = piecewise(500, 1)
    tree = M5Tree(2, output_range=3.0, seed=0)
    tree.add_batch(X, y)
    ours = np.abs(predictions(tree, X_test) - y_test).mean()
    n_leaves = max(tree.tree.n_leaves, 2)
    sk = DecisionTreeRegressor(max_leaf_nodes=n_leaves, random_state=0).fit(X, y)
    theirs = np.abs(sk.predict(X_test) - y_test).mean()
    assert n_leaves <= 8
    assert ours < 1e-2
    assert ours * 20 < theirs


def test_single_linear_function_is_one_exact_leaf():
    rng = np.random.default_rng(2)
    X = rng.random((50, 3))
    y = 1.5 * X[:, 0] - 2.0 * X[:, 1] + 0.25
    tree = M5Tree(3, output_range=4.0, seed=0)
    tree.add_batch(X, y)
    assert tree.tree.n_leaves == 1
    np.testing.assert_allclose(tree.tree.coef[0], [1.5, -2.0, 0.0, 0.25], atol=1e-9)
    value, prob = tree.predict(np.array([10.0, -3.0, 7.0]))
    np.testing.assert_allclose(value, [21.25], atol=1e-8)
    assert prob.tolist() == [1.0]
    assert tree.leaf_count(np.zeros(3)) == 50


def test_car_velocity_change_is_learned():
    env = CarVelocity(random_velocities=True, seed=3)
    rng = np.random.default_rng(4)
    inputs, targets = [], []
    for step in range(1300):
        if step % 60 == 0:
            env.reset()
        state = env.sensation()
        action = int(rng.integers(env.num_actions))
        env.apply(action)
        inputs.append(np.concatenate([state, np.eye(env.num_actions)[action]]))
        targets.append(env.sensation()[1] - state[1])
    X, y = np.array(inputs), np.array(targets)
    tree = M5Tree(X.shape[1], output_range=12.0, seed=0)
    for x, t in zip(X[:1000], y[:1000], strict=True):
        tree.add(x, t)
    error = np.abs(predictions(tree, X[1000:]) - y[1000:]).mean()
    baseline = np.abs(y[1000:] - y[:1000].mean()).mean()
    assert error < 0.003 and error < 0.03 * baseline


def test_rebuild_skipped_when_predicted_exactly():
    tree = M5Tree(2, seed=0)
    assert tree.add([0.0, 0.0], 0.1) == Change.OUTCOMES
    assert tree.add([1.0, 0.5], 0.1) == Change.NONE
    assert tree.add_batch([[0.3, 0.3], [0.7, 0.1]], [0.1, 0.1]) == Change.NONE
    assert tree.rebuilds == 1 and tree.n_examples == 4
    assert tree.add([2.0, 0.0], 0.5) == Change.OUTCOMES
    assert tree.rebuilds == 2
    assert tree.predict(np.array([1.0, 0.5]))[0][0] != 0.5


@pytest.mark.parametrize("make", [M5Tree, LinearSplitsTree])
def test_rebuild_is_a_change_only_if_predictions_move(make):
    X = np.linspace(0.0, 1.0, 50)[:, None]
    tree = make(1, output_range=10.0, seed=0)  # tolerance 0.01
    assert tree.add_batch(X, 2 * X[:, 0]) == Change.OUTCOMES
    assert tree.add(np.array([0.5]), 1.0) == Change.NONE  # predicted exactly: kept
    assert tree.add(np.array([0.5]), 1.0 + 1e-4) == Change.NONE  # rebuilt, moved ~2e-6
    assert tree.rebuilds == 2
    assert tree.add(np.array([0.5]), 1.0 + 1e-4) == Change.NONE
    assert tree.add(np.array([0.5]), 3.0) == Change.OUTCOMES
    # far bounds: the same small change of slope moves predictions at the box's corners
    wide = make(1, output_range=10.0, input_bounds=(np.array([-1e5]), np.array([1e5])), seed=0)
    wide.add_batch(X, 2 * X[:, 0])
    assert wide.add(np.array([0.5]), 1.0 + 1e-4) == Change.NONE  # the slope stayed 2
    assert wide.add(np.array([1.0]), 2.0 + 1e-3) == Change.OUTCOMES


def test_linear_trees_compared_as_functions():
    coef = np.array([[2.0, 0.5]])
    one = FlatTree(leaf_n=np.array([4]), coef=coef)
    split = FlatTree(
        feature=np.array([0, -1, -1]), threshold=np.array([0.5, 0.0, 0.0]),
        equal=np.zeros(3, dtype=np.int8), left=np.array([1, -1, -1]),
        right=np.array([2, -1, -1]), leaf=np.array([-1, 0, 1]), leaf_n=np.array([2, 2]),
        start=np.zeros(3, dtype=np.int64), coef=np.vstack([coef, coef]),
    )
    box = {"lo": np.zeros(1), "hi": np.ones(1), "linear": True, "count_cap": 0}
    assert tree_change(split, one, tol=1e-3, **box) == Change.NONE
    bent = replace(split, coef=np.array([[2.0, 0.5], [2.1, 0.45]]))  # 0.05 at x = 1
    assert tree_change(bent, one, tol=0.04, **box) == Change.OUTCOMES
    assert tree_change(bent, one, tol=0.06, **box) == Change.NONE
    assert tree_change(bent, one, tol=0.04, **{**box, "hi": np.array([0.8])}) == Change.NONE


@pytest.mark.parametrize("all_features", [True, False])
def test_feature_variants_are_accurate(all_features):
    X, y = piecewise(300, 5)
    X_test, y_test = piecewise(300, 6)
    tree = M5Tree(2, output_range=3.0, all_features=all_features, seed=0)
    tree.add_batch(X, y)
    assert np.abs(predictions(tree, X_test) - y_test).mean() < 1e-2
    # The irrelevant second input gets (next to) no weight; the first one does.
    assert np.abs(tree.tree.coef[:, 1]).max() < 1e-3
    assert np.abs(tree.tree.coef[:, 0]).max() > 0.9


def test_feat_pct_is_reproducible_and_valid():
    X, y = piecewise(200, 7)
    X_test, y_test = piecewise(200, 8)
    a = M5Tree(2, output_range=3.0, feat_pct=0.5, seed=11)
    b = M5Tree(2, output_range=3.0, feat_pct=0.5, seed=11)
    a.add_batch(X, y)
    b.add_batch(X, y)
    assert np.array_equal(a.tree.threshold, b.tree.threshold)
    assert np.array_equal(a.tree.coef, b.tree.coef)
    assert np.abs(predictions(a, X_test) - y_test).mean() < 0.05


def test_copy_is_independent():
    X, y = piecewise(100, 9)
    tree = M5Tree(2, output_range=3.0, seed=0)
    tree.add_batch(X[:50], y[:50])
    before = tree.tree.coef.copy()
    twin = tree.copy()
    twin.add_batch(X[50:], -y[50:])
    assert np.array_equal(tree.tree.coef, before) and tree.n_examples == 50
    assert twin.n_examples == 100 and twin.rebuilds == tree.rebuilds + 1


def test_collinear_one_hot_inputs_and_extreme_queries_stay_finite():
    rng = np.random.default_rng(10)
    action = rng.integers(2, size=200)
    X = np.column_stack([rng.random(200), action, 1 - action])
    y = X[:, 0] * np.where(action == 1, 1.0, -1.0) + 0.1 * rng.random(200)
    tree = M5Tree(3, output_range=2.0, seed=0)
    tree.add_batch(X, y)
    assert np.all(np.isfinite(tree.tree.coef)) and np.abs(tree.tree.coef).max() < 100
    for x in rng.uniform(-1e6, 1e6, size=(50, 3)):
        assert np.isfinite(tree.predict(x)[0]).all()


def test_fit_linear_counts_and_masks():
    rng = np.random.default_rng(12)
    X = np.column_stack([rng.random(20), np.full(20, 3.0), rng.random(20)])
    y = 4.0 * X[:, 0] + 1.0
    coef = np.zeros(4)
    err, n_coef = fit_linear(X, y, np.arange(20), np.array([True, True, False]), coef)
    assert err < 1e-9 and n_coef == 1
    np.testing.assert_allclose(coef, [4.0, 0.0, 0.0, 1.0], atol=1e-9)


def test_invalid_inputs_raise():
    tree = M5Tree(2, seed=0)
    assert tree.predict(np.zeros(2))[0].size == 0
    with pytest.raises(ValueError, match="shape"):
        tree.add([1.0, 2.0, 3.0], 0.0)
    with pytest.raises(ValueError, match="finite"):
        tree.add([np.nan, 0.0], 0.0)
    with pytest.raises(ValueError, match="finite"):
        tree.add([0.0, 0.0], np.inf)
    tree.add([0.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="shape"):
        tree.predict(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        tree.predict(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="output_range"):
        M5Tree(2, output_range=-1.0)
    assert M5Tree(2, output_range=0.0).min_sdr == pytest.approx(1e-4)


def test_presorted_order_matches_a_stable_argsort():
    rng = np.random.default_rng(3)
    tree = M5Tree(3)
    for _ in range(12):
        X = rng.integers(0, 4, size=(int(rng.integers(1, 4)), 3)).astype(float)
        tree.add_batch(X, rng.random(X.shape[0]))
        expected = np.argsort(tree.data.X, axis=0, kind="stable").T
        assert np.array_equal(tree.data.order(), expected)


def test_a_shared_store_sorts_once_and_gives_each_tree_its_own_examples_order():
    from rl_agent.models.buffer import InputStore

    rng = np.random.default_rng(5)
    store = InputStore(3, capacity=4)
    trees = [M5Tree(3) for _ in range(3)]
    for tree in trees:
        tree.share_inputs(store)
    for _ in range(40):
        X = rng.integers(0, 5, size=(int(rng.integers(1, 4)), 3)).astype(float)
        ids = store.append(X)
        for tree in trees:
            take = rng.random(len(ids)) < 0.5
            if take.any():
                tree.add_batch(X[take], rng.random(int(take.sum())), ids[take])
        for tree in trees:  # each tree's order, interleaved with the others' appends
            expected = np.argsort(tree.data.X, axis=0, kind="stable").T
            assert np.array_equal(tree.data.order(), expected)
    assert store._order.dtype == np.int32  # one order for the store, none per tree
    assert not any(hasattr(tree, "_order") for tree in trees)
