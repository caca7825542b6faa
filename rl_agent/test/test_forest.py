import numpy as np
import pytest

from rl_agent.models.c45 import C45Tree
from rl_agent.models.forest import Combination, Forest, mean_pairwise_kl, merge_distributions
from rl_agent.models.learner import TreeLearner
from rl_agent.models.m5 import M5Tree


class Constant(TreeLearner):
    """Always predicts 0: the worst tree a forest can hold."""

    def _learn(self, first):
        return False

    def predict(self, x):
        return np.zeros(1), np.ones(1)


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
    made = []

    def mixed(n, rng):
        made.append(C45Tree(n, seed=rng) if not made else Constant(n, seed=rng))
        return made[-1]

    forest = Forest(mixed, 3, n_trees=4, combination="best", assign_prob=1.0, seed=3)
    X, y = threshold_task(200, 2)
    forest.add_batch(X, y)
    assert np.argmax(forest.accuracy) == 0 and forest.accuracy[0] > 0.9
    x = np.array([9.0, 0.0, 0.0])
    assert forest.predict(x)[0].tolist() == [1.0]


def test_weighted_follows_accuracy():
    made = []

    def mixed(n, rng):
        made.append(C45Tree(n, seed=rng) if not made else Constant(n, seed=rng))
        return made[-1]

    forest = Forest(mixed, 3, n_trees=2, combination=Combination.WEIGHTED, assign_prob=1.0,
                    seed=4)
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
    same = [(np.array([0.0, 1.0]), np.array([0.5, 0.5]))] * 3
    assert mean_pairwise_kl(same) == 0.0
    apart = [(np.array([0.0]), np.ones(1)), (np.array([1.0]), np.ones(1))]
    assert np.isclose(mean_pairwise_kl(apart), np.log(100.0))  # the 0.01 floor
    forest = Forest(lambda n, rng: M5Tree(n, output_range=10.0, seed=rng), 1, n_trees=5,
                    output_range=10.0, seed=6)
    X = np.linspace(0, 1, 40)[:, None]
    forest.add_batch(X, 3 * X[:, 0])
    assert forest.confidence(np.array([0.5])) > 0.95


def test_merge_within_threshold():
    values, probs = merge_distributions(
        [(np.array([1.0, 2.0]), np.array([0.5, 0.5])), (np.array([1.00001]), np.ones(1))],
        np.array([0.5, 0.5]), threshold=1e-3,
    )
    assert values.tolist() == [1.0, 2.0] and np.allclose(probs, [0.75, 0.25])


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
