"""The interface of every tree learner (C4.5, M5, linear splits, stump)."""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod

import numpy as np

from rl_agent.models.buffer import ExampleBuffer, InputStore
from rl_agent.models.flat_tree import FlatTree, tree_change
from rl_agent.models.model import TOLERANCE, Change
from rl_common.seeding import SeedLike, make_rng


class TreeLearner(ABC):
    """An incrementally trained tree that maps an input vector to a distribution of outputs.

    Subclasses implement :meth:`_learn` (update ``self.tree`` after new examples were
    appended to ``self.data``) and :meth:`predict`. ``self.tree`` is replaced, never
    modified, so a tree handed out stays valid.

    Training reports what changed against the *reference*: the tree as it was when the
    learner last reported a change. A discrete tree changed when some output's probability
    moved by more than :data:`~rl_agent.models.model.TOLERANCE` anywhere; a linear tree when
    its prediction can move by more than that fraction of the output range over the box of
    inputs (see :meth:`_change_box`). Small moves add up until they are reported.

    Args:
        n_inputs: length of every input vector.
        feat_pct: probability of skipping each split candidate at every build (0.2 in
            forests, 0 for a single tree), redrawn each build.
        seed: random stream (split-candidate skipping, tie breaks).

    Attributes:
        discrete: True if outputs are classes (a distribution over seen values), False if
            continuous (one predicted value with probability 1).
        count_cap: leaf counts up to this value are outputs too (a one-tree forest's
            confidence is its leaf count / 2m); 0 (the default): they are not.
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
        #: The smallest and largest input of each kind seen in training (inf / -inf;
        #: kept by continuous learners only, whose change box they bound).
        self.seen_lo = np.full(n_inputs, np.inf)
        self.seen_hi = np.full(n_inputs, -np.inf)
        self.tree = FlatTree()
        #: Number of full or partial rebuilds so far (build-on-error skips some).
        self.rebuilds = 0
        self.count_cap = 0
        #: The tree at the last reported change (None before any training).
        self._reference: FlatTree | None = None
        #: The largest move of a prediction that is no change (see the class docstring).
        self._tolerance = TOLERANCE

    @property
    def n_examples(self) -> int:
        """Number of training examples so far."""
        return self.data.size

    def share_inputs(self, store: InputStore) -> None:
        """Keep the row numbers of examples in ``store`` (a model's) instead of the rows.

        :meth:`add_batch` then takes the row numbers with the examples.

        Raises:
            ValueError: if the tree has already been trained.
        """
        if self.n_examples:
            raise ValueError("share_inputs must come before any training")
        self.data = ExampleBuffer(self.n_inputs, store=store)

    def add(self, x: np.ndarray, y: float) -> Change:
        """Train on one example; return what changed (see :meth:`add_batch`)."""
        return self.add_batch(np.asarray(x, dtype=np.float64)[None, :], np.array([y], float))

    def add_batch(
        self, X: np.ndarray, y: np.ndarray, ids: np.ndarray | None = None  # noqa: N803
    ) -> Change:
        """Train on several examples, in order; return what changed against the reference.

        ``ids`` are the rows of ``X`` in the shared store (:meth:`share_inputs`), if any.

        Returns:
            ``Change.OUTCOMES`` if a prediction moved beyond the tolerance (always on the
            first training), else ``Change.CONFIDENCE`` if a leaf count below
            ``count_cap`` changed, else ``Change.NONE``; any change makes the current tree
            the reference.

        Raises:
            ValueError: if the shapes do not match ``n_inputs`` or a value is not finite,
                or the tree shares a store and ``ids`` is missing.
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
        self.data.extend(X, y, ids)
        if len(y) and not self.discrete:  # the change box of linear leaves
            np.minimum(self.seen_lo, X.min(axis=0), out=self.seen_lo)
            np.maximum(self.seen_hi, X.max(axis=0), out=self.seen_hi)
        if not self._learn(first):
            return Change.NONE
        if self._reference is None:
            change = Change.ALL if self.count_cap else Change.OUTCOMES
        else:
            lo, hi = self._change_box()
            change = tree_change(
                self.tree, self._reference, linear=not self.discrete, lo=lo, hi=hi,
                tol=self._tolerance, count_cap=self.count_cap,
            )
        if change:
            self._reference = self.tree
        return change

    def _change_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the box of inputs over which trees are compared: all of them.

        A discrete tree's outputs do not depend on where in a leaf an input lies, so the
        comparison needs no bounds.
        """
        return np.full(self.n_inputs, -np.inf), np.full(self.n_inputs, np.inf)

    @abstractmethod
    def _learn(self, first: int) -> bool:
        """Update the tree after examples ``first ..`` were appended.

        Returns:
            True if ``self.tree`` was replaced (its predictions may differ), False if it
            is the same object.
        """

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
        """Bytes held by the tree and its own training data (a shared store not counted)."""
        return self.data.nbytes + self.tree.nbytes
