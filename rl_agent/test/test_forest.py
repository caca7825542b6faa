import numpy as np
import pytest

from rl_agent.models.c45 import C45Tree
from rl_agent.models.flat_tree import FlatTree
from rl_agent.models.forest import (
    Combination,
    Forest,
    combine,
    continuous_confidence,
    discrete_confidence,
)
from rl_agent.models.learner import TreeLearner
from rl_agent.models.m5 import M5Tree
from rl_agent.models.model import Change


class Constant(TreeLearner):
    """Always predicts 0 and never changes: the worst tree a forest can hold."""

    value = 0.0

    def _learn(self, first):
        return False

    def predict(self, x):
        return np.array([self.value]), np.ones(1)


class One(Constant):
    """Always predicts 1."""

    value = 1.0


class Counter(TreeLearner):
    """Predicts how many examples it saw: every example changes it (and it is never right)."""

    def _learn(self, first):
        n = float(self.n_examples)
        self.tree = FlatTree(leaf_n=np.array([self.n_examples]), start=np.array([0, 1]),
                             values=np.array([-n]), counts=np.ones(1))
        return True

    def predict(self, x):
        return np.array([-float(self.n_examples)]), np.ones(1)


def mixed(first, others, n_first=1):
    """A tree factory: ``n_first`` trees of kind ``first``, then trees of kind ``others``."""
    made = []

    def make(n, rng):
        made.append((first if len(made) < n_first else others)(n, seed=rng))
        return made[-1]

    return make


def padded(parts):
    """Distributions as the compiled helpers take them: values, probs, lengths."""
    width = max(len(v) for v, _ in parts)
    values, probs = np.zeros((len(parts), width)), np.zeros((len(parts), width))
    for t, (v, p) in enumerate(parts):
        values[t, : len(v)], probs[t, : len(p)] = v, p
    return values, probs, np.array([len(v) for v, _ in parts])


def c45(n, rng):
    return C45Tree(n, seed=rng)


def threshold_task(n, seed):
    rng = np.random.default_rng(seed)
    X = rng.integers(0, 10, size=(n, 3)).astype(float)
    return X, (X[:, 0] > 4).astype(float)


def test_assignment_probability_and_at_least_one_tree():
    forest = Forest(c45, 3, n_trees=5, seed=1)
    X, y = threshold_task(2000, 0)
    forest.add_batch(X, y)
    counts = np.array([t.n_examples for t in forest.trees])
    expected = 0.55 + 0.45**5 / 5  # own draw, plus the fallback when no tree took it
    assert np.allclose(counts / 2000, expected, atol=0.03)
    assert counts.sum() >= 2000
    single = Forest(c45, 3, n_trees=1, assign_prob=0.0, seed=1)
    single.add_batch(X[:50], y[:50])
    assert single.trees[0].n_examples == 50  # nobody took them: the fallback tree did


def test_average_learns_and_sums_to_one():
    forest = Forest(c45, 3, n_trees=5, seed=2)
    X, y = threshold_task(300, 1)
    forest.add_batch(X, y)
    for x, target in zip(X[:50], y[:50], strict=True):
        values, probs = forest.predict(x)
        assert np.isclose(probs.sum(), 1.0) and (probs > 0).all()
        assert values[np.argmax(probs)] == target
        assert 0.0 <= forest.confidence(x) <= 1.0


def test_best_picks_the_most_accurate_tree():
    forest = Forest(mixed(C45Tree, Constant), 3, n_trees=4, combination="best",
                    assign_prob=1.0, seed=3)
    X, y = threshold_task(200, 2)
    forest.add_batch(X, y)
    assert np.argmax(forest.accuracy) == 0 and forest.accuracy[0] > 0.9
    x = np.array([9.0, 0.0, 0.0])
    assert forest.predict(x)[0].tolist() == [1.0]


def test_weighted_follows_accuracy():
    forest = Forest(mixed(C45Tree, Constant), 3, n_trees=2, combination=Combination.WEIGHTED,
                    assign_prob=1.0, seed=4)
    X, y = threshold_task(400, 3)
    forest.add_batch(X, y)
    acc = forest.accuracy
    values, probs = forest.predict(np.array([9.0, 0.0, 0.0]))
    p_one = probs[values == 1.0].sum()
    assert np.isclose(p_one, acc[0] / acc.sum(), atol=1e-9)


def test_separate_predicts_with_a_full_data_tree():
    forest = Forest(c45, 3, n_trees=3, combination="separate", seed=5)
    X, y = threshold_task(100, 4)
    forest.add_batch(X, y)
    assert forest.full_tree.n_examples == 100
    x = X[0]
    assert [a.tolist() for a in forest.predict(x)] == [
        a.tolist() for a in forest.full_tree.predict(x)
    ]


def test_confidence_of_agreeing_and_disagreeing_trees():
    same = padded([(np.array([0.0, 1.0]), np.array([0.5, 0.5]))] * 3)
    assert discrete_confidence(*same, 3) == 1.0
    apart = padded([(np.array([0.0]), np.ones(1)), (np.array([1.0]), np.ones(1))])
    assert discrete_confidence(*apart, 2) == 0.0  # KL ln(100) at the 0.01 floor
    half = padded([(np.array([0.0]), np.ones(1)), (np.array([0.0, 1.0]), np.array([0.5, 0.5]))])
    kl = (np.log(1 / 0.5) + 0.5 * np.log(0.5 / 1.0) + 0.5 * np.log(0.5 / 0.01)) / 2
    assert np.isclose(discrete_confidence(*half, 2), 1 - kl / np.log(100.0))
    means = padded([(np.array([1.0]), np.ones(1)), (np.array([3.0]), np.ones(1))])
    assert np.isclose(continuous_confidence(*means, 2, 10.0), 1 - np.std([1, 3], ddof=1) / 10)
    forest = Forest(lambda n, rng: M5Tree(n, output_range=10.0, seed=rng), 1, n_trees=5,
                    output_range=10.0, seed=6)
    X = np.linspace(0, 1, 40)[:, None]
    forest.add_batch(X, 3 * X[:, 0])
    assert forest.confidence(np.array([0.5])) > 0.95


def test_merge_within_threshold():
    parts = padded([(np.array([1.0, 2.0]), np.array([0.5, 0.5])),
                    (np.array([1.00001]), np.ones(1)), (np.array([7.0]), np.ones(1))])
    out_v, out_p = np.zeros(6), np.zeros(6)
    k = combine(*parts, np.array([0.5, 0.5, 0.0]), 1e-3, out_v, out_p)
    assert out_v[:k].tolist() == [1.0, 2.0] and np.allclose(out_p[:k], [0.75, 0.25])


def learnt(forest, n=400, seed=0):
    X, y = threshold_task(n, seed)
    forest.add_batch(X, y)
    return forest


# A correctly predicted example (x0 = 9 -> 1): every tree's leaf is pure and stays so.
RIGHT = (np.array([[9.0, 3.0, 3.0]]), np.array([1.0]))
# A mispredicted one: every tree rebuilds, and its predictions change.
WRONG = (np.array([[9.0, 3.0, 3.0]]), np.array([0.0]))


def test_average_changes_only_when_a_tree_does():
    forest = learnt(Forest(c45, 3, n_trees=5, assign_prob=1.0, seed=9))
    assert forest.add_batch(*RIGHT) == Change.NONE
    assert forest.add_batch(*WRONG) == Change.ALL


def test_best_changes_with_the_best_tree_only():
    forest = learnt(Forest(mixed(C45Tree, Counter), 3, n_trees=3, combination="best",
                           assign_prob=1.0, seed=10))
    assert np.argmax(forest.accuracy) == 0
    assert forest.add_batch(*RIGHT) == Change.CONFIDENCE  # the counters changed, not tree 0
    assert forest.add_batch(*WRONG) == Change.ALL


def test_best_changes_when_another_tree_becomes_the_best():
    forest = Forest(mixed(Constant, One), 1, n_trees=2, combination="best", assign_prob=1.0,
                    seed=11)
    x = np.zeros((1, 1))
    assert forest.add_batch(np.zeros((3, 1)), np.zeros(3)) == Change.OUTCOMES  # first best
    for _ in range(3):  # tree 1 catches up; a tie keeps tree 0; no tree ever changes
        assert forest.add_batch(x, np.ones(1)) == Change.NONE
    assert forest.add_batch(x, np.ones(1)) == Change.OUTCOMES
    assert forest.predict(x[0])[0].tolist() == [1.0]


def test_weighted_changes_with_weighted_trees_or_weights():
    forest = learnt(Forest(mixed(C45Tree, Counter), 3, n_trees=2, combination="weighted",
                           assign_prob=1.0, seed=12), n=3000)
    assert forest.weights()[1] == 0.0  # the counter was never right
    assert forest.add_batch(*RIGHT) == Change.CONFIDENCE  # weights moved < 1e-3, tree 0 same
    assert forest.add_batch(*WRONG) == Change.ALL
    few = learnt(Forest(mixed(C45Tree, Constant), 3, n_trees=2, combination="weighted",
                        assign_prob=1.0, seed=13), n=20)
    before = few.weights()
    change = few.add_batch(np.array([[1.0, 0.0, 0.0]]), np.zeros(1))  # both right: w moves
    assert np.abs(few.weights() - before).sum() > 1e-3 and change & Change.OUTCOMES


def test_separate_changes_with_the_full_data_tree():
    forest = learnt(Forest(mixed(Counter, C45Tree, n_first=2), 3, n_trees=2,
                           combination="separate", assign_prob=1.0, seed=14))
    assert isinstance(forest.full_tree, C45Tree)
    assert forest.add_batch(*RIGHT) == Change.CONFIDENCE
    assert forest.add_batch(*WRONG) == Change.ALL


def test_one_tree_confidence_follows_small_leaf_counts():
    forest = Forest(c45, 3, n_trees=1, m=5, seed=15)
    X = np.array([[9.0, 0.0, 0.0]] * 3)
    forest.add_batch(X, np.ones(3))
    # leaf count 3 -> 4: below m, the confidence moves, the factored model's known flag not
    assert forest.add_batch(X[:1], np.ones(1)) == Change.CONFIDENCE
    assert forest.add_batch(X[:1], np.ones(1)) == Change.ALL  # 4 -> 5: known from here
    assert forest.add_batch(X[:1], np.ones(1)) == Change.CONFIDENCE  # 5 -> 6: below 2m
    forest.add_batch(np.repeat(X[:1], 10, axis=0), np.ones(10))
    assert forest.confidence(X[0]) == 1.0
    assert forest.add_batch(X[:1], np.ones(1)) == Change.NONE  # past 2m: no change


def test_copy_is_independent():
    forest = Forest(c45, 3, n_trees=3, seed=7)
    X, y = threshold_task(100, 5)
    forest.add_batch(X, y)
    before = [forest.predict(x)[1].tolist() for x in X[:20]]
    clone = forest.copy()
    clone.add_batch(X[:50], 1 - y[:50])
    assert [forest.predict(x)[1].tolist() for x in X[:20]] == before
    assert clone.n_examples == 150 and forest.n_examples == 100


def test_errors_and_empty():
    with pytest.raises(ValueError, match="valid: average, best, weighted, separate"):
        Forest(c45, 2, combination="median")
    with pytest.raises(ValueError, match="n_trees"):
        Forest(c45, 2, n_trees=0)
    empty = Forest(c45, 2)
    assert empty.predict(np.zeros(2))[0].size == 0 and empty.confidence(np.zeros(2)) == 0.0


@pytest.mark.parametrize("make", [
    lambda n, rng: C45Tree(n, feat_pct=0.2, seed=rng),
    lambda n, rng: M5Tree(n, output_range=2.0, feat_pct=0.2, seed=rng),
])
@pytest.mark.parametrize("combination", ["average", "best", "separate"])
def test_a_shared_store_holds_each_input_once_and_changes_no_prediction(make, combination):
    from rl_agent.models.buffer import InputStore

    rng = np.random.default_rng(4)
    X = rng.integers(0, 4, size=(300, 3)).astype(float)
    y = (X[:, 0] > 1) + 0.5 * (X[:, 1] == 2)
    store = InputStore(3)
    shared = Forest(make, 3, combination=combination, seed=7, store=store)
    own = Forest(make, 3, combination=combination, seed=7)
    for lo in range(0, 300, 30):
        ids = store.append(X[lo : lo + 30])
        assert shared.add_batch(X[lo : lo + 30], y[lo : lo + 30], ids) == own.add_batch(
            X[lo : lo + 30], y[lo : lo + 30])
    assert store.size == 300
    for a, b in zip(shared.trees, own.trees, strict=True):
        assert a.data.store is store and b.data.store is not store  # row numbers only
        np.testing.assert_array_equal(a.data.X, b.data.X)
    for x in X[:50]:
        for u, v in zip(shared.predict(x), own.predict(x), strict=True):
            np.testing.assert_array_equal(u, v)
    assert shared.nbytes < own.nbytes
    with pytest.raises(ValueError, match="row numbers"):
        shared.add_batch(X[:1], y[:1])  # a store's trees need the rows' numbers
