import numpy as np
import pytest

from rl_agent.models.model import Change
from rl_agent.models.stump import Stump


def test_splits_at_the_midpoint_of_the_best_cut():
    X = np.arange(10.0)[:, None]
    y = (X[:, 0] > 6).astype(float)
    stump = Stump(1, seed=0)
    stump.add_batch(X, y)
    t = stump.tree
    assert (t.feature[0], t.threshold[0], t.equal[0]) == (0, 6.5, 0)
    assert t.n_leaves == 2 and t.leaf_n.tolist() == [7, 3]
    assert stump.predict(np.array([6.4]))[0].tolist() == [0.0]
    assert stump.predict(np.array([6.6]))[0].tolist() == [1.0]


def test_equal_split_and_best_input():
    rng = np.random.default_rng(0)
    X = rng.integers(0, 5, size=(200, 3)).astype(float)
    y = (X[:, 2] == 3).astype(float)
    stump = Stump(3, seed=0)
    stump.add_batch(X, y)
    t = stump.tree
    assert (t.feature[0], t.threshold[0], t.equal[0]) == (2, 3.0, 1)
    for x, target in zip(X, y, strict=True):
        values, probs = stump.predict(x)
        assert values.tolist() == [target] and probs.tolist() == [1.0]


def test_frequencies_on_each_side():
    X = np.array([[0.0], [0.0], [0.0], [0.0], [1.0], [1.0]])
    y = np.array([1.0, 1.0, 1.0, 2.0, 5.0, 5.0])
    stump = Stump(1, seed=0)
    stump.add_batch(X, y)
    values, probs = stump.predict(np.zeros(1))
    assert values.tolist() == [1.0, 2.0] and probs.tolist() == [0.75, 0.25]
    assert stump.predict(np.ones(1))[0].tolist() == [5.0]
    assert stump.leaf_count(np.zeros(1)) == 4


def test_rebuilt_after_every_update():
    rng = np.random.default_rng(1)
    X = rng.integers(0, 5, size=(30, 2)).astype(float)
    stump = Stump(2, seed=0)
    for x in X:
        stump.add(x, float(x[1] > 2))
    stump.add_batch(X[:5], (X[:5, 1] > 2).astype(float))
    assert stump.rebuilds == 31 and stump.n_examples == 35
    assert stump.tree.feature[0] == 1
    assert not stump.add_batch(np.zeros((0, 2)), np.zeros(0))
    assert stump.rebuilds == 31


def test_change_reported_only_when_a_prediction_moves():
    X = np.arange(10.0)[:, None]
    stump = Stump(1, seed=0)
    assert stump.add_batch(X, (X[:, 0] > 4).astype(float)) == Change.OUTCOMES
    assert stump.add(np.array([9.0]), 1.0) == Change.NONE  # rebuilt: same split, pure sides
    assert stump.add(np.array([9.0]), 0.0) == Change.OUTCOMES
    assert stump.rebuilds == 3


def test_constant_inputs_give_one_leaf():
    stump = Stump(2, seed=0)
    stump.add_batch(np.ones((3, 2)), np.array([0.0, 1.0, 1.0]))
    assert stump.tree.n_leaves == 1 and stump.tree.n_nodes == 1
    values, probs = stump.predict(np.array([7.0, -3.0]))
    assert values.tolist() == [0.0, 1.0] and np.allclose(probs, [1 / 3, 2 / 3])


def test_feat_pct_skips_inputs():
    rng = np.random.default_rng(2)
    X = rng.integers(0, 5, size=(100, 2)).astype(float)
    y = (X[:, 0] <= 1).astype(float) + 0.5 * (X[:, 1] <= 1)  # input 0 is the better one
    chosen = []
    for seed in range(20):
        stump = Stump(2, feat_pct=0.5, seed=seed, tie_margin=0.0)
        stump.add_batch(X, y)
        chosen.append(int(stump.tree.feature[0]))
        assert stump.tree.leaf_n.sum() == 100
    assert set(chosen) == {-1, 0, 1}  # both, one or no input skipped
    plain = Stump(2, seed=0, tie_margin=0.0)
    plain.add_batch(X, y)
    assert plain.tree.feature[0] == 0


def test_copy_is_independent_and_errors():
    stump = Stump(2, seed=0)
    stump.add_batch(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([0.0, 1.0]))
    clone = stump.copy()
    clone.add_batch(np.array([[0.0, 0.0]] * 5), np.full(5, 3.0))
    assert stump.predict(np.zeros(2))[0].tolist() == [0.0]
    assert 3.0 in clone.predict(np.zeros(2))[0].tolist()
    with pytest.raises(ValueError):
        stump.predict(np.zeros(3))
    with pytest.raises(ValueError):
        stump.add(np.array([np.nan, 0.0]), 1.0)
    with pytest.raises(ValueError):
        Stump(2, tie_margin=-0.1)
    assert Stump(2, seed=0).predict(np.zeros(2))[0].size == 0
