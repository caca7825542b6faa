"""The interface of every tree learner (C4.5, M5, linear splits, stump)."""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod

import numpy as np

from rl_agent.models.buffer import ExampleBuffer
from rl_agent.models.flat_tree import FlatTree
from rl_common.seeding import SeedLike, make_rng


class TreeLearner(ABC):
    """An incrementally trained tree that maps an input vector to a distribution of outputs.

    Subclasses implement :meth:`_learn` (update ``self.tree`` after new examples were
    appended to ``self.data``) and :meth:`predict`.

    Args:
        n_inputs: length of every input vector.
        feat_pct: probability of skipping each split candidate at every build (0.2 in
            forests, 0 for a single tree), redrawn each build.
        seed: random stream (split-candidate skipping, tie breaks).

    Attributes:
        discrete: True if outputs are classes (a distribution over seen values), False if
            continuous (one predicted value with probability 1).
    """

    discrete: bool = True

    def __init__(self, n_inputs: int, *, feat_pct: float = 0.0, seed: SeedLike = None) -> None:
        if n_inputs < 1:
            raise ValueError(f"n_inputs must be >= 1, got {n_inputs}")
        if not 0.0 <= feat_pct < 1.0:
            raise ValueError(f"feat_pct must be in [0, 1), got {feat_pct}")
        self.n_inputs = n_inputs
        self.feat_pct = feat_pct
        self.rng = make_rng(seed)
        self.data = ExampleBuffer(n_inputs)
        self.tree = FlatTree()
        #: Number of full or partial rebuilds so far (build-on-error skips some).
        self.rebuilds = 0

    @property
    def n_examples(self) -> int:
        """Number of training examples so far."""
        return self.data.size

    def add(self, x: np.ndarray, y: float) -> bool:
        """Train on one example; return True if the tree (its splits or leaves) changed."""
        return self.add_batch(np.asarray(x, dtype=np.float64)[None, :], np.array([y], float))

    def add_batch(self, X: np.ndarray, y: np.ndarray) -> bool:  # noqa: N803
        """Train on several examples, in order; return True if the tree changed.

        Raises:
            ValueError: if the shapes do not match ``n_inputs`` or a value is not finite.
        """
        X = np.asarray(X, dtype=np.float64)  # noqa: N806
        y = np.asarray(y, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_inputs or y.shape != (X.shape[0],):
            raise ValueError(
                f"expected X of shape (n, {self.n_inputs}) and y of shape (n,), "
                f"got {X.shape} and {y.shape}"
            )
        if not (np.isfinite(X).all() and np.isfinite(y).all()):
            raise ValueError("inputs and targets must be finite")
        first = self.data.size
        self.data.extend(X, y)
        return self._learn(first)

    @abstractmethod
    def _learn(self, first: int) -> bool:
        """Update the tree after examples ``first ..`` were appended; return if it changed."""

    @abstractmethod
    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(values, probabilities)`` for input ``x``.

        Probabilities are positive and sum to 1; a continuous learner returns one value with
        probability 1. Before any training both arrays are empty.
        """

    def leaf_count(self, x: np.ndarray) -> int:
        """Return the number of training examples in the leaf that ``x`` reaches."""
        if self.n_examples == 0:
            return 0
        return int(self.tree.leaf_n[self.tree.find_leaf(np.asarray(x, dtype=np.float64))])

    def copy(self) -> TreeLearner:
        """Return an independent learner: training either leaves the other unchanged."""
        return copy.deepcopy(self)

    @property
    def nbytes(self) -> int:
        """Bytes held by the training data and the tree."""
        return self.data.nbytes + self.tree.nbytes
