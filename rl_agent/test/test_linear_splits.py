import numpy as np
import pytest
from sklearn.tree import DecisionTreeRegressor

from rl_agent.models.linear_splits import LinearSplitsTree
from rl_agent.models.model import Change


def piecewise(n, seed, grid=False):
    rng = np.random.default_rng(seed)
    X = rng.random((n, 2))
    if grid:  # at most 100 unique values: every one is a split candidate
        X[:, 0] = rng.integers(100, size=n) / 100
    y = np.where(X[:, 0] < 0.5, 2 * X[:, 0], 3 - X[:, 0])
    return X, y


def predictions(tree, X):
    return np.array([tree.predict(x)[0][0] for x in X])


def test_piecewise_linear_is_two_linear_leaves():
    X, y = piecewise(300, 0, grid=True)
    X_test, y_test = piecewise(500, 1, grid=True)
    tree = LinearSplitsTree(2, output_range=3.0, seed=0)
    tree.add_batch(X, y)
    assert tree.tree.n_leaves == 2 and tree.tree.feature[0] == 0
    assert tree.tree.threshold[0] == 0.49
    np.testing.assert_allclose(tree.tree.coef, [[2.0, 0.0, 0.0], [-1.0, 0.0, 3.0]], atol=1e-9)
    ours = np.abs(predictions(tree, X_test) - y_test).mean()
    sk = DecisionTreeRegressor(max_leaf_nodes=2, random_state=0).fit(X, y)
    assert ours < 1e-8
    assert ours * 20 < np.abs(sk.predict(X_test) - y_test).mean()
    n_left = int((X[:, 0] <= 0.49).sum())
    assert [tree.leaf_count([0.1, 0.0]), tree.leaf_count([0.9, 0.0])] == [n_left, 300 - n_left]


def test_single_linear_function_is_one_leaf():
    rng = np.random.default_rng(2)
    X = rng.random((60, 3))
    y = -0.5 * X[:, 0] + 3.0 * X[:, 2] - 1.0
    tree = LinearSplitsTree(3, output_range=4.0, seed=0)
    tree.add_batch(X, y)
    assert tree.tree.n_leaves == 1
    np.testing.assert_allclose(tree.tree.coef[0], [-0.5, 0.0, 3.0, -1.0], atol=1e-9)
    value, prob = tree.predict(np.array([2.0, 5.0, 1.0]))
    np.testing.assert_allclose(value, [1.0], atol=1e-8)
    assert prob.tolist() == [1.0]


def test_noisy_targets_are_fitted():
    rng = np.random.default_rng(3)
    X, y = piecewise(400, 4)
    tree = LinearSplitsTree(2, output_range=3.0, seed=0)
    tree.add_batch(X, y + 0.01 * rng.standard_normal(400))
    X_test, y_test = piecewise(300, 5)
    assert tree.tree.n_leaves > 2
    assert np.abs(predictions(tree, X_test) - y_test).mean() < 0.01


def test_rebuild_skipped_when_predicted_exactly():
    tree = LinearSplitsTree(2, seed=0)
    assert tree.add([0.0, 0.0], 0.3) == Change.OUTCOMES
    assert tree.add_batch([[1.0, 0.5], [0.2, 0.9]], [0.3, 0.3]) == Change.NONE
    assert tree.rebuilds == 1
    assert tree.add([2.0, 0.0], 1.0) == Change.OUTCOMES
    assert tree.rebuilds == 2 and tree.n_examples == 4


def test_feat_pct_is_reproducible_and_valid():
    X, y = piecewise(150, 6)
    a = LinearSplitsTree(2, output_range=3.0, feat_pct=0.5, seed=7)
    b = LinearSplitsTree(2, output_range=3.0, feat_pct=0.5, seed=7)
    a.add_batch(X, y)
    b.add_batch(X, y)
    assert np.array_equal(a.tree.threshold, b.tree.threshold)
    assert np.array_equal(a.tree.coef, b.tree.coef)
    X_test, y_test = piecewise(200, 8)
    assert np.abs(predictions(a, X_test) - y_test).mean() < 0.05


def test_copy_is_independent_and_predictions_finite():
    X, y = piecewise(100, 9)
    tree = LinearSplitsTree(2, output_range=3.0, seed=0)
    tree.add_batch(X[:50], y[:50])
    before = tree.tree.coef.copy()
    twin = tree.copy()
    twin.add_batch(X[50:], -y[50:])
    assert np.array_equal(tree.tree.coef, before) and tree.n_examples == 50
    assert twin.n_examples == 100
    for x in np.random.default_rng(10).uniform(-1e6, 1e6, size=(30, 2)):
        assert np.isfinite(tree.predict(x)[0]).all()


def test_invalid_inputs_raise():
    tree = LinearSplitsTree(2, seed=0)
    assert tree.predict(np.zeros(2))[1].size == 0
    with pytest.raises(ValueError, match="shape"):
        tree.add_batch(np.zeros((2, 3)), np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        tree.add([0.0, np.nan], 0.0)
    tree.add([0.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="shape"):
        tree.predict(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="finite"):
        tree.predict(np.array([np.inf, 0.0]))
    with pytest.raises(ValueError, match="output_range"):
        LinearSplitsTree(2, output_range=np.nan)
