"""A random forest of tree learners (the release's MultipleClassifiers), TEXPLORE's model.

Each training example goes to each tree independently with probability ``assign_prob``
(0.55); if no tree takes it, one tree drawn at random does. The assignment is made once,
when the example arrives. Trees differ by their examples and by the split candidates they
skip (``feat_pct``, given to the trees).

How the trees' predictions combine (the weighted merge of their distributions, and the
confidence) is implemented once, in compiled helpers that both :meth:`Forest.predict` and
the packed query (:mod:`rl_agent.models.packed`) call.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from enum import StrEnum

import numba
import numpy as np

from rl_agent.models.buffer import InputStore
from rl_agent.models.flat_tree import FlatTree, tree_change
from rl_agent.models.learner import TreeLearner
from rl_agent.models.model import TOLERANCE, Change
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
        store: the model's input rows, shared by every tree (each keeps row numbers into
            it: :meth:`TreeLearner.share_inputs`); :meth:`add_batch` then takes the rows'
            numbers. None: each tree keeps its own rows.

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
        store: InputStore | None = None,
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
        if store is not None:
            for tree in [*self.trees, *([self.full_tree] if self.full_tree else [])]:
                tree.share_inputs(store)
        for tree in self.trees:
            # leaf counts below m decide the factored model's known flag; a single tree's,
            # below 2m, its confidence
            tree.count_cap = 2 * m if n_trees == 1 else m
        #: Each tree as it was when its counts below m last changed (the known flag).
        self._known_refs: list[FlatTree | None] = [None] * n_trees
        self.discrete = self.trees[0].discrete
        self._hits = np.zeros(n_trees)
        self.n_examples = 0
        # The best tree and the weights at the last reported change (BEST, WEIGHTED).
        self._reference_best = -1
        self._reference_weights = np.zeros(n_trees)

    @property
    def n_trees(self) -> int:
        """Number of trees (the SEPARATE combination's full-data tree not counted)."""
        return len(self.trees)

    @property
    def accuracy(self) -> np.ndarray:
        """Each tree's fraction of examples predicted right before training on them."""
        return self._hits / max(1, self.n_examples)

    def add_batch(
        self, X: np.ndarray, y: np.ndarray, ids: np.ndarray | None = None  # noqa: N803
    ) -> Change:
        """Train on examples in order; return what in the forest's predictions changed.

        ``ids`` are the rows of ``X`` in the forest's store, if it has one.

        Returns:
            ``Change.OUTCOMES`` when the combined distribution may have moved: AVERAGE, a
            tree changed; SEPARATE, the full-data tree changed; BEST, the best tree is
            another one or changed; WEIGHTED, a tree with weight changed or the weights
            moved by more than :data:`~rl_agent.models.model.TOLERANCE` in sum; and, for
            every combination, a tree's leaf counts below m changed (the factored model's
            known flag: :func:`~rl_agent.models.factored.known_at`).
            ``Change.CONFIDENCE`` when the confidence may have moved: a tree changed (one
            tree: its leaf counts below 2m, or its predictions, changed). Moves are
            measured against the forest at its last reported change.
        """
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
        changes = [Change.NONE] * self.n_trees
        if track:
            for i in range(n):
                for t, tree in enumerate(self.trees):
                    self._hits[t] += self._correct(tree, X[i], y[i])
                    if take[i, t]:
                        changes[t] |= tree.add_batch(
                            X[i : i + 1], targets[i : i + 1, t],
                            None if ids is None else ids[i : i + 1],
                        )
        else:
            for t, tree in enumerate(self.trees):
                rows = take[:, t]
                if rows.any():
                    changes[t] = tree.add_batch(X[rows], targets[rows, t],
                                                None if ids is None else ids[rows])
        full = Change.NONE
        if self.full_tree is not None:
            full = self.full_tree.add_batch(X, y, ids)
        self.n_examples += n
        known = [self._known_moved(t, c) for t, c in enumerate(changes)]
        return self._change(changes, full, any(known))

    def _known_moved(self, t: int, change: Change) -> bool:
        """Return True if the inputs where tree ``t``'s leaf holds m examples may have moved.

        Those leaves decide the factored model's known flag (every tree's leaf holds at least m
        examples); ``change`` is what the tree's training reported.
        """
        if not change:
            return False
        tree, ref = self.trees[t].tree, self._known_refs[t]
        if ref is not None:
            everywhere = np.full(self.n_inputs, np.inf)
            counts = tree_change(tree, ref, linear=False, lo=-everywhere, hi=everywhere,
                                 tol=np.inf, count_cap=self.m, threshold=True)  # known only
            if not counts:
                return False
        self._known_refs[t] = tree
        return True

    def _change(self, changes: list[Change], full: Change, known: bool) -> Change:
        """Combine the trees' changes as :meth:`add_batch` describes."""
        moved = [bool(c & Change.OUTCOMES) for c in changes]
        confidence = any(moved) if self.n_trees > 1 else bool(changes[0])
        if self.combination is Combination.AVERAGE:
            outcomes = any(moved)
        elif self.combination is Combination.SEPARATE:
            outcomes = bool(full & Change.OUTCOMES)
        elif self.combination is Combination.BEST:
            best = int(np.argmax(self._hits))
            outcomes = best != self._reference_best or moved[best]
            if outcomes:
                self._reference_best = best
        else:
            weights = self.weights()[: self.n_trees]
            used = (weights > 0) | (self._reference_weights > 0)
            outcomes = any(m for m, u in zip(moved, used, strict=True) if u) or (
                np.abs(weights - self._reference_weights).sum() > TOLERANCE
            )
            if outcomes:
                self._reference_weights = weights
        return (Change.OUTCOMES if outcomes or known else Change.NONE) | (
            Change.CONFIDENCE if confidence else Change.NONE
        )

    def weights(self) -> np.ndarray:
        """Return each tree's weight in the combined distribution, the full-data tree last.

        AVERAGE 1/n each, WEIGHTED the trees' shares of correct predictions (1/n each before
        any), BEST 1 for the most accurate tree, SEPARATE 1 for the full-data tree.
        """
        n = self.n_trees
        w = np.zeros(n + 1)
        if self.combination is Combination.SEPARATE:
            w[n] = 1.0
        elif self.combination is Combination.BEST:
            w[int(np.argmax(self._hits))] = 1.0
        elif self.combination is Combination.WEIGHTED and self._hits.sum() > 0:
            w[:n] = self._hits / self._hits.sum()
        else:
            w[:n] = 1.0 / n
        return w

    def _correct(self, tree: TreeLearner, x: np.ndarray, y: float) -> bool:
        values, probs = tree.predict(x)
        if values.size == 0:
            return False
        near = np.abs(values - y) <= self.merge_threshold
        return bool(probs[near].sum() > 0.5)

    def _parts(self, x: np.ndarray, full: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return every tree's distribution at ``x`` as padded ``(values, probs, lengths)``.

        Row t is tree t's; with ``full`` one more row holds the full-data tree's (empty
        when the forest has none).
        """
        parts = [tree.predict(x) for tree in self.trees]
        if full:
            tree = self.full_tree
            parts.append(tree.predict(x) if tree is not None else (np.zeros(0), np.zeros(0)))
        lengths = np.array([v.size for v, _ in parts], dtype=np.int64)
        width = max(1, int(lengths.max()))
        values = np.zeros((len(parts), width))
        probs = np.zeros((len(parts), width))
        for t, (v, p) in enumerate(parts):
            values[t, : v.size] = v
            probs[t, : v.size] = p
        return values, probs, lengths

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(values, probabilities)``: the combined distribution of the output.

        The trees' distributions are summed with :meth:`weights`; outcomes closer than the
        merge threshold are one (:func:`combine`). Before any training both arrays are
        empty.
        """
        if self.n_examples == 0:
            return np.zeros(0), np.zeros(0)
        values, probs, lengths = self._parts(x, full=True)
        out_v = np.zeros(values.size)
        out_p = np.zeros(values.size)
        k = combine(values, probs, lengths, self.weights(), self.merge_threshold, out_v, out_p)
        return out_v[:k], out_p[:k]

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
        values, probs, lengths = self._parts(x, full=False)
        if self.discrete:
            return discrete_confidence(values, probs, lengths, self.n_trees)
        return continuous_confidence(values, probs, lengths, self.n_trees, self.output_range)

    def copy(self) -> Forest:
        """Return an independent forest: training either leaves the other unchanged."""
        return copy.deepcopy(self)

    @property
    def nbytes(self) -> int:
        """Bytes held by the trees (a shared store not counted)."""
        trees = self.trees + ([self.full_tree] if self.full_tree is not None else [])
        return sum(tree.nbytes for tree in trees)


@numba.njit(nogil=True, cache=True, inline="always")
def combine(values, probs, lengths, weights, threshold, out_v, out_p):  # pragma: no cover
    """Write the weighted sum of the trees' distributions into ``out_v``, ``out_p``.

    Tree t's distribution is ``values[t, :lengths[t]]`` with ``probs[t, :lengths[t]]``;
    trees of weight 0 and outcomes of probability 0 are skipped. An outcome joins the first
    collected outcome closer than ``threshold`` (the release's rule). The result is
    normalised to sum to 1. Return the number of outcomes.
    """
    k = 0
    for t in range(lengths.size):
        w = weights[t]
        if w == 0.0:
            continue
        for j in range(lengths[t]):
            p = probs[t, j]
            if p <= 0:
                continue
            v = values[t, j]
            merged = False
            for q in range(k):
                if out_v[q] == v or abs(out_v[q] - v) < threshold:
                    out_p[q] += p * w
                    merged = True
                    break
            if not merged:
                out_v[k] = v
                out_p[k] = p * w
                k += 1
    if k > 0:
        s = 0.0
        for q in range(k):
            s += out_p[q]
        for q in range(k):
            out_p[q] /= s
    return k


@numba.njit(nogil=True, cache=True, inline="always")
def discrete_confidence(values, probs, lengths, n_trees):  # pragma: no cover (compiled)
    """Return the confidence of the first ``n_trees`` trees' discrete distributions.

    It is 1 - the mean KL divergence over ordered pairs / ln(100), in [0, 1], with
    probabilities floored at 0.01.
    """
    kl = 0.0
    last_p, last_q, last_term = 1.0, 1.0, 0.0  # the latest term, often met again
    for a in range(n_trees):
        for b in range(n_trees):
            if a == b:
                continue
            for j in range(lengths[a]):
                p = probs[a, j]
                if p <= 0:
                    continue
                q = 0.0
                found = False
                for jj in range(lengths[b]):
                    if values[b, jj] == values[a, j]:
                        q += probs[b, jj]
                        found = True
                if not found or q < _KL_FLOOR:
                    q = _KL_FLOOR
                if p != last_p or q != last_q:
                    last_p, last_q, last_term = p, q, p * np.log(p / q)
                kl += last_term
    c = 1.0 - kl / (n_trees * (n_trees - 1)) / _KL_SCALE
    return min(1.0, max(0.0, c))


@numba.njit(nogil=True, cache=True, inline="always")
def continuous_confidence(values, probs, lengths, n_trees, output_range):  # pragma: no cover
    """Return the confidence of the first ``n_trees`` trees' continuous predictions.

    It is 1 - sd(the trees' mean predictions) / ``output_range``, in [0, 1] (a tree
    without a prediction counts as predicting 0).
    """
    mean = 0.0
    for a in range(n_trees):
        m = 0.0
        for j in range(lengths[a]):
            m += values[a, j] * probs[a, j]
        mean += m
    mean /= n_trees
    var = 0.0
    for a in range(n_trees):
        m = 0.0
        for j in range(lengths[a]):
            m += values[a, j] * probs[a, j]
        var += (m - mean) ** 2
    sd = np.sqrt(var / (n_trees - 1))
    return min(1.0, max(0.0, 1.0 - sd / output_range))
