"""A random forest of tree learners (the release's MultipleClassifiers), TEXPLORE's model.

Each training example goes to each tree independently with probability ``assign_prob``
(0.55); if no tree takes it, one tree drawn at random does. The assignment is made once,
when the example arrives. Trees differ by their examples and by the split candidates they
skip (``feat_pct``, given to the trees).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from enum import StrEnum

import numpy as np

from rl_agent.models.learner import TreeLearner
from rl_common.seeding import SeedLike, make_rng

#: ln(100): the KL divergence that maps to confidence 0 (a 0.01 probability floor).
_KL_SCALE = float(np.log(100.0))
_KL_FLOOR = 0.01


class Combination(StrEnum):
    """How a forest turns its trees' predictions into one."""

    AVERAGE = "average"
    """Mean of the trees' distributions (outcomes within the merge threshold are one)."""
    BEST = "best"
    """The distribution of the tree that predicted past examples best."""
    WEIGHTED = "weighted"
    """Mean of the trees' distributions weighted by their accuracy."""
    SEPARATE = "separate"
    """A tree trained on every example predicts; the forest only gives the confidence."""


#: Builds one tree from ``(n_inputs, seed)``.
TreeFactory = Callable[[int, np.random.Generator], TreeLearner]


class Forest:
    """Several trees of one kind that predict one output together.

    Args:
        make_tree: builds a tree for ``(n_inputs, rng)``.
        n_inputs: length of every input vector.
        n_trees: number of trees (the release's ``nmodels``).
        combination: see :class:`Combination` (a member or its string value).
        assign_prob: probability that a tree trains on a given example.
        merge_threshold: outcomes closer than this are one outcome when averaging, and a
            continuous prediction this close to the truth counts as correct for accuracy.
        noise: half-width of the uniform noise added to each tree's copy of a target (the
            release adds 0.2 x threshold for continuous trees in deterministic domains, so
            that the trees differ).
        output_range: range of the output (continuous trees' confidence is
            1 - sd(tree predictions) / output_range).
        m: known threshold of the agent; a single tree's confidence is leaf count / (2m).
        seed: random stream of the assignment, the noise and the trees.

    Raises:
        ValueError: for a non-positive ``n_trees``, ``m`` or ``output_range``, or an unknown
            combination.
    """

    def __init__(
        self,
        make_tree: TreeFactory,
        n_inputs: int,
        *,
        n_trees: int = 5,
        combination: Combination | str = Combination.AVERAGE,
        assign_prob: float = 0.55,
        merge_threshold: float = 0.0,
        noise: float = 0.0,
        output_range: float = 1.0,
        m: int = 5,
        seed: SeedLike = None,
    ) -> None:
        if n_trees < 1:
            raise ValueError(f"n_trees must be >= 1, got {n_trees}")
        if m < 1:
            raise ValueError(f"m must be >= 1, got {m}")
        if not output_range > 0:
            raise ValueError(f"output_range must be > 0, got {output_range}")
        try:
            self.combination = Combination(combination)
        except ValueError:
            valid = ", ".join(c.value for c in Combination)
            raise ValueError(f"unknown combination {combination!r}; valid: {valid}") from None
        self.rng = make_rng(seed)
        self.n_inputs = n_inputs
        self.assign_prob = assign_prob
        self.merge_threshold = merge_threshold
        self.noise = noise
        self.output_range = output_range
        self.m = m
        self.trees = [make_tree(n_inputs, self.rng) for _ in range(n_trees)]
        self.full_tree = (
            make_tree(n_inputs, self.rng) if self.combination is Combination.SEPARATE else None
        )
        self.discrete = self.trees[0].discrete
        self._hits = np.zeros(n_trees)
        self.n_examples = 0

    @property
    def n_trees(self) -> int:
        """Number of trees (the SEPARATE combination's full-data tree not counted)."""
        return len(self.trees)

    @property
    def accuracy(self) -> np.ndarray:
        """Each tree's fraction of examples predicted right before training on them."""
        return self._hits / max(1, self.n_examples)

    def add_batch(self, X: np.ndarray, y: np.ndarray) -> bool:  # noqa: N803
        """Train on examples in order; return True if any tree changed."""
        X = np.asarray(X, dtype=np.float64)  # noqa: N806
        y = np.asarray(y, dtype=np.float64)
        track = self.combination in (Combination.BEST, Combination.WEIGHTED)
        n = len(y)
        take = self.rng.random((n, self.n_trees)) < self.assign_prob
        for i in np.flatnonzero(~take.any(axis=1)):
            take[i, self.rng.integers(self.n_trees)] = True
        targets = np.broadcast_to(y[:, None], take.shape)
        if self.noise > 0:
            targets = targets + self.rng.uniform(-self.noise, self.noise, take.shape)
        if track:
            for i in range(n):
                for t, tree in enumerate(self.trees):
                    self._hits[t] += self._correct(tree, X[i], y[i])
                    if take[i, t]:
                        tree.add(X[i], targets[i, t])
            changed = True
        else:
            changed = False
            for t, tree in enumerate(self.trees):
                rows = take[:, t]
                if rows.any():
                    changed |= tree.add_batch(X[rows], targets[rows, t])
        if self.full_tree is not None:
            changed |= self.full_tree.add_batch(X, y)
        self.n_examples += n
        return changed

    def _correct(self, tree: TreeLearner, x: np.ndarray, y: float) -> bool:
        values, probs = tree.predict(x)
        if values.size == 0:
            return False
        near = np.abs(values - y) <= self.merge_threshold
        return bool(probs[near].sum() > 0.5)

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(values, probabilities)``: the combined distribution of the output.

        Before any training both arrays are empty.
        """
        if self.n_examples == 0:
            return np.zeros(0), np.zeros(0)
        if self.combination is Combination.SEPARATE:
            return self.full_tree.predict(x)
        if self.combination is Combination.BEST:
            return self.trees[int(np.argmax(self._hits))].predict(x)
        weights = np.ones(self.n_trees)
        if self.combination is Combination.WEIGHTED and self._hits.sum() > 0:
            weights = self.n_trees * self._hits / self._hits.sum()
        parts = [tree.predict(x) for tree in self.trees]
        return merge_distributions(parts, weights / self.n_trees, self.merge_threshold)

    def confidence(self, x: np.ndarray) -> float:
        """Return how much the trees agree at ``x``, in [0, 1] (0 before any training).

        Discrete trees: 1 - mean pairwise KL divergence / ln(100), probabilities floored
        at 0.01. Continuous trees: 1 - sd(tree predictions) / output range. A forest of
        one tree: leaf count / (2m).
        """
        if self.n_examples == 0:
            return 0.0
        if self.n_trees == 1:
            return min(1.0, self.trees[0].leaf_count(x) / (2.0 * self.m))
        parts = [tree.predict(x) for tree in self.trees]
        if self.discrete:
            return float(np.clip(1.0 - mean_pairwise_kl(parts) / _KL_SCALE, 0.0, 1.0))
        means = np.array([v @ p if v.size else 0.0 for v, p in parts])
        return float(np.clip(1.0 - means.std(ddof=1) / self.output_range, 0.0, 1.0))

    def copy(self) -> Forest:
        """Return an independent forest: training either leaves the other unchanged."""
        return copy.deepcopy(self)

    @property
    def nbytes(self) -> int:
        """Bytes held by the trees."""
        trees = self.trees + ([self.full_tree] if self.full_tree is not None else [])
        return sum(tree.nbytes for tree in trees)


def merge_distributions(
    parts: list[tuple[np.ndarray, np.ndarray]], weights: np.ndarray, threshold: float
) -> tuple[np.ndarray, np.ndarray]:
    """Return the weighted sum of distributions; outcomes within ``threshold`` merge.

    An outcome joins the first already-collected outcome closer than ``threshold`` (the
    release's rule); the result is normalised to sum to 1.
    """
    out_values: list[float] = []
    out_probs: list[float] = []
    for (values, probs), weight in zip(parts, weights, strict=True):
        for value, prob in zip(values, probs, strict=True):
            if prob <= 0:
                continue
            for k, seen in enumerate(out_values):
                if seen == value or abs(seen - value) < threshold:
                    out_probs[k] += prob * weight
                    break
            else:
                out_values.append(float(value))
                out_probs.append(float(prob * weight))
    probs = np.array(out_probs)
    return np.array(out_values), probs / probs.sum()


def mean_pairwise_kl(parts: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Return the mean KL divergence over ordered pairs of distinct distributions."""
    total, n = 0.0, len(parts)
    for i in range(n):
        vi, pi = parts[i]
        for j in range(n):
            if i == j:
                continue
            vj, pj = parts[j]
            for value, prob in zip(vi, pi, strict=True):
                if prob <= 0:
                    continue
                match = pj[vj == value]
                q = max(float(match.sum()), _KL_FLOOR) if match.size else _KL_FLOOR
                total += prob * np.log(prob / q)
    return total / (n * (n - 1))
