"""C4.5 decision trees over discrete outputs, built on error and partially rebuilt.

The tree is trained incrementally. The first example builds it; afterwards each new example
is routed to its leaf and, if fewer than 75% of that leaf's outputs equal the new one, the
tree is rebuilt for it; otherwise only that leaf's counts grow. A rebuild, as the
release's, walks the new example's path from the root: a node whose best split is still
the same keeps it and the child off the path as it is (absorbed examples included); below
the first node whose best split changed, the subtree is built anew from its examples. An
update so costs the path's split searches plus that subtree, not the whole tree.

Splits test one input: ``x <= v`` or ``x == v`` for every value ``v`` seen at the node
except the largest one. The criterion is the gain ratio (natural-log entropies); a node
becomes a leaf when its outputs are all equal or no split reaches a gain ratio of 1e-4. A
leaf predicts the empirical frequencies of the outputs that reached it.

All building runs in numba-compiled functions over flat arrays (no per-node objects).
Which candidates a node skips (``feat_pct``) is a hash of the tree's salt, the node's path
from the root and the candidate, fixed for the tree's life: the same node over the same
examples finds the same split at every rebuild, so a rebuild keeps what one new example
does not change (a redraw at every build changed the best split of some node on most
rebuilds, and all below it was searched again). A rebuild also keeps a node's split when
it ties with the best one. Tie breaks come from a small splitmix64 stream seeded from the
learner's numpy generator at every build.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from rl_agent.models.flat_tree import FlatTree, find_leaf
from rl_agent.models.learner import TreeLearner
from rl_common.seeding import SeedLike

#: Build modes of a node during a rebuild: search from scratch, search but reuse the old
#: split and untouched subtrees when the best split is unchanged, copy the old subtree
#: (its nodes and leaves, without looking at its examples).
_FULL, _CHECK, _KEEP = 0, 1, 2


class OldTree(NamedTuple):
    """The tree a rebuild reuses (:class:`~rl_agent.models.flat_tree.FlatTree`'s arrays).

    ``value_ids`` holds the leaves' outputs as class ids of the rebuild's numbering.
    """

    feature: np.ndarray
    threshold: np.ndarray
    equal: np.ndarray
    left: np.ndarray
    right: np.ndarray
    leaf: np.ndarray
    leaf_n: np.ndarray
    start: np.ndarray
    value_ids: np.ndarray
    counts: np.ndarray


class DiscreteTreeLearner(TreeLearner):
    """A tree learner whose leaves hold output values and counts (C4.5, stump)."""

    discrete = True

    def _check_input(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.n_inputs,):
            raise ValueError(f"expected an input of shape ({self.n_inputs},), got {x.shape}")
        if not np.isfinite(x).all():
            raise ValueError("inputs must be finite")
        return x

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the distinct outputs seen in the leaf of ``x`` and their frequencies.

        Raises:
            ValueError: if ``x`` does not have shape ``(n_inputs,)`` or is not finite.
        """
        x = self._check_input(x)
        if self.n_examples == 0:
            return np.zeros(0), np.zeros(0)
        tree = self.tree
        j = tree.find_leaf(x)
        lo, hi = tree.start[j], tree.start[j + 1]
        counts = tree.counts[lo:hi]
        return tree.values[lo:hi].copy(), counts / counts.sum()


class C45Tree(DiscreteTreeLearner):
    """A C4.5 tree rebuilt on prediction errors, as the release's ``C45Tree`` (mode 1).

    Args:
        n_inputs: length of every input vector.
        feat_pct: probability of skipping each (input, value) split candidate, both of its
            test types at once, redrawn at every build (the release: 0.2 in forests).
        seed: random stream (candidate skipping, tie breaks).
        min_gain_ratio: a node whose best gain ratio is below this becomes a leaf (1e-4).
        tie_margin: candidates whose gain ratios differ by less than this tie, and a tie is
            broken uniformly at random. The release's C4.5 code sets 0 (the first best
            candidate in scan order wins, no randomness; ratios are summed one example at
            a time, so mathematically equal ones may differ in their last bits); the
            default 1e-9 makes exactly equal ratios, up to rounding, tie as the paper
            describes.
        equal_splits: also try ``x == v`` tests (the release: always on).
        error_threshold: rebuild when the new output's frequency in its leaf is below this
            (0.75).
        resolution: outputs closer than half of this to an output seen before are that
            output (its class); 0 (the default): every distinct value is a class.
            Continuous outputs otherwise make every example a class of its own, which no
            leaf predicts, so nearly every example rebuilds the tree.
        partial_rebuild: rebuild only along the mispredicted example's path, keeping the
            subtrees off it (the release's behaviour); False rebuilds the whole tree from
            all examples every time (subtrees that absorbed examples may then split
            differently).

    Attributes:
        split_searches: number of nodes whose split was searched so far (a diagnostic of how
            much partial rebuilds save).
    """

    def __init__(
        self,
        n_inputs: int,
        *,
        feat_pct: float = 0.0,
        seed: SeedLike = None,
        min_gain_ratio: float = 1e-4,
        tie_margin: float = 1e-9,
        equal_splits: bool = True,
        error_threshold: float = 0.75,
        resolution: float = 0.0,
        partial_rebuild: bool = True,
    ) -> None:
        super().__init__(n_inputs, feat_pct=feat_pct, seed=seed)
        if tie_margin < 0:
            raise ValueError(f"tie_margin must be >= 0, got {tie_margin}")
        self.min_gain_ratio = float(min_gain_ratio)
        self.tie_margin = float(tie_margin)
        self.equal_splits = bool(equal_splits)
        self.error_threshold = float(error_threshold)
        self.partial_rebuild = bool(partial_rebuild)
        if not resolution >= 0:
            raise ValueError(f"resolution must be >= 0, got {resolution}")
        self.resolution = float(resolution)
        self.split_searches = 0
        #: The root's key of the candidate-skipping hash (fixed for the tree's life).
        self._salt = np.uint64(self.rng.integers(2**63))
        # The distinct outputs so far, ascending, and the class id of each example (what
        # np.unique(data.y, return_inverse=True) gives), extended as examples arrive.
        self._classes = np.zeros(0)
        self._cls = np.zeros(0, dtype=np.int64)

    def _learn(self, first: int) -> bool:
        if self.n_examples == first:
            return False
        if self.resolution > 0:
            self._snap(first)
        if first > 0:
            tree = self.tree
            leaf_n, counts = tree.leaf_n.copy(), tree.counts.copy()
            wrong = absorb(
                tree.feature, tree.threshold, tree.equal, tree.left, tree.right, tree.leaf,
                tree.start, tree.values, leaf_n, counts, self.data.rows_from(first),
                self.data.y[first:], self.error_threshold,
            )
            if wrong < 0:
                # Replace, not mutate, so that a published tree never changes under a reader.
                # (dataclasses.replace, without its per-call field introspection)
                new = FlatTree.__new__(FlatTree)
                new.__dict__.update(tree.__dict__, leaf_n=leaf_n, counts=counts)
                self.tree = new
                return True
            # the examples before ``wrong`` stay absorbed: kept subtrees keep their counts
            self._rebuild(first + wrong, leaf_n, counts)
        else:
            self._rebuild(-1, self.tree.leaf_n, self.tree.counts)
        return True

    def _snap(self, first: int) -> None:
        """Replace each output from ``first`` on by the seen output within resolution / 2.

        The output of every class is the first value seen in it; a new value farther than
        resolution / 2 from every class starts a new one.
        """
        y = self.data.y
        classes = self._classes
        half = 0.5 * self.resolution
        for i in range(first, y.size):
            v = y[i]
            k = int(np.searchsorted(classes, v))
            near = [c for c in classes[max(0, k - 1) : k + 1] if abs(c - v) <= half]
            if near:
                y[i] = min(near, key=lambda c, v=v: abs(c - v))
            else:
                classes = np.insert(classes, k, v)

    def _class_ids(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the distinct outputs (ascending) and every example's index among them."""
        y = self.data.y
        done = self._cls.size
        if done < y.size:
            new = y[done:]
            ids = np.searchsorted(self._classes, new)
            if (ids < self._classes.size).all() and (self._classes[ids] == new).all():
                self._cls = np.concatenate([self._cls, ids])
            else:  # a new output value: renumber all
                self._classes, cls = np.unique(y, return_inverse=True)
                self._cls = cls.astype(np.int64).ravel()
        return self._classes, self._cls

    def _rebuild(self, dirty: int, leaf_n: np.ndarray, counts: np.ndarray) -> None:
        """Rebuild the tree for examples ``dirty ..`` (-1: all of them; see :func:`build`).

        ``leaf_n`` and ``counts`` are the tree's leaf counts with the examples absorbed
        before ``dirty``.
        """
        classes, cls = self._class_ids()
        tree = self.tree
        partial = self.partial_rebuild and dirty > 0
        old = OldTree(tree.feature, tree.threshold, tree.equal, tree.left, tree.right,
                      tree.leaf, leaf_n, tree.start, np.searchsorted(classes, tree.values),
                      counts)
        (feature, threshold, equal, left, right, leaf, leaf_n, start, value_ids, counts,
         searched) = build(
            self.data.X, cls, classes.size,
            new_search(self.feat_pct, self.tie_margin, self.equal_splits, self.rng, self._salt),
            self.min_gain_ratio, old, dirty if partial else -1,
        )
        self.tree = FlatTree(
            feature=feature, threshold=threshold, equal=equal, left=left, right=right,
            leaf=leaf, leaf_n=leaf_n, start=start, values=classes[value_ids], counts=counts,
        )
        self.split_searches += int(searched)
        self.rebuilds += 1


def seed_state(rng: np.random.Generator) -> np.ndarray:
    """Return a fresh splitmix64 state drawn from ``rng``."""
    return np.array([rng.integers(2**63)], dtype=np.uint64)


#: splitmix64's increment (the golden ratio in 64 bits).
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


class Search(NamedTuple):
    """The split-search settings of one build (see :class:`C45Tree`) and its streams."""

    feat_pct: float  # probability that a node skips a candidate
    margin: float  # ratios closer than this tie
    equal_splits: bool  # also try x == v
    salt: np.uint64  # the root's key of the skipping hash (the tree's)
    state: np.ndarray  # (1,) uint64: the splitmix64 stream of tie breaks
    bits: np.ndarray  # (1,) float64 scratch: a candidate's value ...
    ubits: np.ndarray  # ... and the same memory read as uint64, for the hash


def new_search(
    feat_pct: float, margin: float, equal_splits: bool, rng: np.random.Generator,
    salt: np.uint64,
) -> Search:
    """Return the :class:`Search` of one build, its tie-break stream drawn from ``rng``."""
    bits = np.zeros(1)
    return Search(float(feat_pct), float(margin), bool(equal_splits), np.uint64(salt),
                  seed_state(rng), bits, bits.view(np.uint64))


@numba.njit(nogil=True, cache=True, inline="always")
def mix(z):  # pragma: no cover (compiled)
    """Return splitmix64's finaliser of the uint64 ``z`` (a well-spread 64-bit hash)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@numba.njit(nogil=True, cache=True, inline="always")
def unit(z):  # pragma: no cover (compiled)
    """Return the top 53 bits of the uint64 ``z`` as a float in [0, 1)."""
    return (z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@numba.njit(nogil=True, cache=True)
def uniform(state):  # pragma: no cover (compiled)
    """Advance the splitmix64 ``state`` (a one-element uint64 array); return a float in [0, 1)."""
    state[0] += _GOLDEN
    return unit(mix(state[0]))


@numba.njit(nogil=True, cache=True, inline="always")
def child_key(key, side):  # pragma: no cover (compiled)
    """Return the skipping-hash key of a node's child (``side`` 0: left, 1: right)."""
    return mix(key ^ (_GOLDEN * np.uint64(side + 1)))


@numba.njit(nogil=True, cache=True, inline="always")
def skipped(search, key, dim, value):  # pragma: no cover (compiled)
    """Return True if the node of ``key`` skips the candidate ``x[dim] <= / == value``.

    A hash of the node's key, the input and the value's bits, below ``feat_pct``: the same
    at every build, whatever else the node holds.
    """
    if search.feat_pct == 0.0:
        return False
    search.bits[0] = value
    z = mix(key ^ mix(search.ubits[0] + _GOLDEN * np.uint64(dim + 1)))
    return unit(z) < search.feat_pct


@numba.njit(nogil=True, cache=True, inline="always")
def xlogx(c):  # pragma: no cover (compiled)
    """Return ``c log c`` (0 for 0): a class count's term of an entropy sum."""
    return c * np.log(c) if c > 0 else 0.0


@numba.njit(nogil=True, cache=True)
def split_ratio(n_left, s_left, n_right, s_right, info_all):  # pragma: no cover (compiled)
    """Return the gain ratio of a split into ``n_left`` and ``n_right`` examples.

    ``s_left`` and ``s_right`` are the sums of :func:`xlogx` over each side's class counts
    (a side's entropy is ``log n - s / n``); ``info_all`` is the entropy of all of them. A
    split with an empty side scores 0 (no division by 0).
    """
    if n_left == 0 or n_right == 0:
        return 0.0
    n = n_left + n_right
    info_left = np.log(n_left) - s_left / n_left
    info_right = np.log(n_right) - s_right / n_right
    p_left = n_left / n
    p_right = n_right / n
    gain = info_all - (p_left * info_left + p_right * info_right)
    split_info = -(p_left * np.log(p_left) + p_right * np.log(p_right))
    return gain / split_info if split_info > 0.0 else 0.0


@numba.njit(nogil=True, cache=True)
def gain_ratio(left_counts, n_left, total_counts, n, info_all):  # pragma: no cover
    """Return the gain ratio of splitting ``n`` examples into ``n_left`` and the rest.

    ``left_counts`` and ``total_counts`` count the examples of each output class on the left
    and in all; ``info_all`` is the entropy of ``total_counts`` (see :func:`split_ratio`).
    """
    s_left = 0.0
    s_right = 0.0
    for k in range(total_counts.size):
        s_left += xlogx(left_counts[k])
        s_right += xlogx(total_counts[k] - left_counts[k])
    return split_ratio(n_left, s_left, n - n_left, s_right, info_all)


@numba.njit(nogil=True, cache=True)
def entropy(counts, n):  # pragma: no cover (compiled)
    """Return the natural-log entropy of class ``counts`` summing to ``n``."""
    info = 0.0
    for k in range(counts.size):
        if counts[k] > 0:
            p = counts[k] / n
            info -= p * np.log(p)
    return info


@numba.njit(nogil=True, cache=True)
def is_better(ratio, best, n_ties, margin, state):  # pragma: no cover (compiled)
    """Decide whether candidate ``ratio`` replaces ``best``; return (replace, new n_ties).

    Within ``margin`` of the best it is a tie, kept with probability 1 / (ties so far), which
    makes the choice uniform among tied candidates.
    """
    if abs(best - ratio) < margin:
        n_ties += 1
        return uniform(state) < 1.0 / n_ties, n_ties
    if ratio > best:
        return True, 1
    return False, n_ties


@numba.njit(nogil=True, cache=True)
def _slots(X):  # noqa: N803  # pragma: no cover (compiled)
    """Return (slot, uniq, offset): a numbering of the distinct values of every input.

    The distinct values of input ``dim``, ascending, get the consecutive slots
    ``offset[dim] .. offset[dim + 1] - 1``; ``slot[i, dim]`` is the slot of ``X[i, dim]``
    and ``uniq[s]`` the value of slot ``s``. Columns of integers in a short range (one-hot,
    small counters) are numbered by a table lookup, other columns by a sort.
    """
    n, d = X.shape
    slot = np.empty((n, d), dtype=np.int64)
    uniq = np.empty(n * d)
    offset = np.zeros(d + 1, dtype=np.int64)
    table = np.empty(2 * n + 2, dtype=np.int64)
    k = 0
    for dim in range(d):
        offset[dim] = k
        lo_v = X[0, dim]
        hi_v = lo_v
        integral = True
        for i in range(n):
            v = X[i, dim]
            if v != np.floor(v):
                integral = False
                break
            if v < lo_v:
                lo_v = v
            elif v > hi_v:
                hi_v = v
        if integral and hi_v - lo_v < table.size:
            span = int(hi_v - lo_v) + 1
            table[:span] = -1
            for i in range(n):
                table[int(X[i, dim] - lo_v)] = 0
            for t in range(span):
                if table[t] == 0:
                    table[t] = k
                    k += 1
            for i in range(n):
                s = table[int(X[i, dim] - lo_v)]
                slot[i, dim] = s
                uniq[s] = X[i, dim]  # a value of the data (as a sort would give -0.0)
        else:
            order = np.argsort(X[:, dim])
            prev = 0.0
            for i in range(n):
                v = X[order[i], dim]
                if i == 0 or v != prev:
                    uniq[k] = v
                    prev = v
                    k += 1
                slot[order[i], dim] = k - 1
    offset[d] = k
    return slot, uniq, offset


@numba.njit(nogil=True, cache=True)
def _best_split(
    slot, uniq, offset, cls, idx, lo, hi, total, info_all, search, key, keep,
    hist, seen, present, below,
):  # pragma: no cover (compiled)
    """Return (gain ratio, input, value, is_equal) of the best split of ``idx[lo:hi]``.

    The node's candidates are those :func:`skipped` leaves it (``key``: its hash key);
    ``keep`` is the split it had (input -1: none), returned when its ratio ties with the
    best (:func:`_kept`). The gain ratio is -1 when no candidate was tried. The values of
    each input are visited in ascending order through class histograms per value
    (``_slots``): ``hist`` (slots x classes) and ``seen`` (slots) are given zeroed and left
    zeroed; ``present`` and ``below`` are scratch space.
    """
    m = hi - lo
    n_classes = total.size
    d = slot.shape[1]
    margin, state = search.margin, search.state
    best, best_dim, best_val, best_eq = -1.0, -1, 0.0, 0
    keep_ratio = -1.0
    n_ties = 0
    for i in range(lo, hi):
        e = idx[i]
        c = cls[e]
        r_e = slot[e]
        for dim in range(d):
            r = r_e[dim]
            seen[r] += 1
            hist[r * n_classes + c] += 1
    for dim in range(d):
        # The slots present at the node in ascending order: scan the input's slots when
        # they are few, else collect the present ones from the examples and sort them.
        r0, r1 = offset[dim], offset[dim + 1]
        n_present = 0
        if r1 - r0 <= 4 * m + 16:
            for r in range(r0, r1):
                if seen[r] > 0:
                    present[n_present] = r
                    n_present += 1
        else:
            for i in range(lo, hi):
                r = slot[idx[i], dim]
                if seen[r] > 0:
                    present[n_present] = r
                    n_present += 1
                    seen[r] = -seen[r]  # mark as collected
            for p in range(n_present):
                seen[present[p]] = -seen[present[p]]
            present[:n_present].sort()
        below[:] = 0
        n_below = 0
        for p in range(n_present - 1):  # the largest value is no cut
            r = present[p]
            base = r * n_classes
            for k in range(n_classes):
                below[k] += hist[base + k]
            n_group = seen[r]
            n_below += n_group
            v = uniq[r]
            if not skipped(search, key, dim, v):
                ratio = gain_ratio(below, n_below, total, m, info_all)
                take, n_ties = is_better(ratio, best, n_ties, margin, state)
                if take:
                    best, best_dim, best_val, best_eq = ratio, dim, v, 0
                if keep[0] == dim and keep[1] == v and keep[2] == 0:
                    keep_ratio = ratio
                # x == min splits the node as x <= min does: tried once, as the cut.
                if search.equal_splits and p > 0:
                    ratio = gain_ratio(hist[base : base + n_classes], n_group, total, m,
                                       info_all)
                    take, n_ties = is_better(ratio, best, n_ties, margin, state)
                    if take:
                        best, best_dim, best_val, best_eq = ratio, dim, v, 1
                    if keep[0] == dim and keep[1] == v and keep[2] == 1:
                        keep_ratio = ratio
        for p in range(n_present):
            r = present[p]
            seen[r] = 0
            base = r * n_classes
            for k in range(n_classes):
                hist[base + k] = 0
    if _kept(keep_ratio, best, margin):
        return keep_ratio, keep[0], keep[1], keep[2]
    return best, best_dim, best_val, best_eq


@numba.njit(nogil=True, cache=True, inline="always")
def _kept(keep_ratio, best, margin):  # pragma: no cover (compiled)
    """Return True if a node's old split, of ratio ``keep_ratio``, ties with the ``best``.

    A tie (closer than ``margin``) keeps the split the node has, so that a rebuild keeps
    the subtree below it; with ``margin`` 0 only the best split is kept, as a full build.
    """
    return keep_ratio >= 0.0 and best - keep_ratio < margin


#: A build scans each input's values through class histograms per value, the release's
#: way, while the histograms (distinct input values times output classes) stay within
#: this many counts and there are at most :data:`HIST_CLASSES` classes; otherwise it
#: sorts each node's values (:func:`_best_split_sorted`). Continuous outputs, whose every
#: value is a class, made the histograms O(examples^2): 550 MB and 18 s for one tree of
#: 6000 Mountain Car-like examples.
HIST_CELLS = 1 << 20
HIST_CLASSES = 64


class SortScratch(NamedTuple):
    """Scratch space of :func:`_best_split_sorted`, allocated once per build."""

    xl: np.ndarray  # (n + 1,): xlogx(c)
    keys: np.ndarray  # (n,): the node's slots of one input, ascending
    order: np.ndarray  # (n,): the positions in idx of those examples
    bucket: np.ndarray  # (n + 1,): counting-sort scratch
    below: np.ndarray  # (classes,): counts below the cut, kept zeroed
    group: np.ndarray  # (classes,): counts of the current value, kept zeroed


@numba.njit(nogil=True, cache=True)
def _sort_scratch(n, n_classes):  # pragma: no cover (compiled)
    """Return the :class:`SortScratch` of a build of ``n`` examples and ``n_classes``."""
    xl = np.empty(n + 1)
    for c in range(n + 1):
        xl[c] = xlogx(c)
    return SortScratch(xl, np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64),
                       np.empty(n + 1, dtype=np.int64), np.zeros(n_classes, dtype=np.int64),
                       np.zeros(n_classes, dtype=np.int64))


@numba.njit(nogil=True, cache=True)
def _sorted_slots(slot, offset, idx, lo, hi, dim, S):  # noqa: N803  # pragma: no cover
    """Sort input ``dim``'s slots of ``idx[lo:hi]`` into ``S.keys`` (positions: ``S.order``).

    ``S.keys[:m]`` gets the slots ascending, ``S.order[:m]`` their positions in ``idx``: a
    counting sort when the input has at most about twice as many distinct values as the
    node has examples, else a sort.
    """
    m = hi - lo
    keys, order, bucket = S.keys, S.order, S.bucket
    r0 = offset[dim]
    span = offset[dim + 1] - r0
    if span <= 2 * m + 16:
        bucket[: span + 1] = 0
        for i in range(lo, hi):
            bucket[slot[idx[i], dim] - r0 + 1] += 1
        for r in range(span):
            bucket[r + 1] += bucket[r]
        for i in range(lo, hi):
            r = slot[idx[i], dim] - r0
            order[bucket[r]] = i
            bucket[r] += 1
        for p in range(m):
            keys[p] = slot[idx[order[p]], dim]
    else:
        for i in range(m):
            keys[i] = slot[idx[lo + i], dim]
        by_value = np.argsort(keys[:m])
        for p in range(m):
            order[p] = lo + by_value[p]
        keys[:m] = keys[by_value]


@numba.njit(nogil=True, cache=True)
def _best_split_sorted(
    slot, uniq, offset, cls, idx, lo, hi, total, s_total, info_all, search, key, keep,
    S,  # noqa: N803
):  # pragma: no cover (compiled)
    """:func:`_best_split` by sorting: the same candidates, in the same order, O(1) each.

    Each input's slots at the node are sorted (:func:`_sorted_slots`); the class counts
    below the cut and in the current value's group are kept with their :func:`xlogx` sums
    (``s_total``: the node's) updated one example at a time, so that memory is
    O(examples + classes) however many distinct inputs and outputs there are. ``S`` is a
    :class:`SortScratch`.
    """
    m = hi - lo
    keys, order, xl, below, group = S.keys, S.order, S.xl, S.below, S.group
    margin, state = search.margin, search.state
    best, best_dim, best_val, best_eq = -1.0, -1, 0.0, 0
    keep_ratio = -1.0
    n_ties = 0
    for dim in range(slot.shape[1]):
        _sorted_slots(slot, offset, idx, lo, hi, dim, S)
        n_below = 0
        s_below, s_above = 0.0, s_total
        i = 0
        while i < m:
            r = keys[i]
            s_group, s_rest = 0.0, s_total
            j = i
            while j < m and keys[j] == r:
                c = cls[idx[order[j]]]
                b, g, t = below[c], group[c], total[c]
                s_below += xl[b + 1] - xl[b]
                s_above += xl[t - b - 1] - xl[t - b]
                s_group += xl[g + 1] - xl[g]
                s_rest += xl[t - g - 1] - xl[t - g]
                below[c] = b + 1
                group[c] = g + 1
                j += 1
            n_group = j - i
            n_below += n_group
            # As in _best_split: the largest value is no cut, x == min no equal test.
            v = uniq[r]
            if j < m and not skipped(search, key, dim, v):
                ratio = split_ratio(n_below, s_below, m - n_below, s_above, info_all)
                take, n_ties = is_better(ratio, best, n_ties, margin, state)
                if take:
                    best, best_dim, best_val, best_eq = ratio, dim, v, 0
                if keep[0] == dim and keep[1] == v and keep[2] == 0:
                    keep_ratio = ratio
                if search.equal_splits and i > 0:
                    ratio = split_ratio(n_group, s_group, m - n_group, s_rest, info_all)
                    take, n_ties = is_better(ratio, best, n_ties, margin, state)
                    if take:
                        best, best_dim, best_val, best_eq = ratio, dim, v, 1
                    if keep[0] == dim and keep[1] == v and keep[2] == 1:
                        keep_ratio = ratio
            for q in range(i, j):
                group[cls[idx[order[q]]]] = 0
            i = j
        for i in range(lo, hi):
            below[cls[idx[i]]] = 0
    if _kept(keep_ratio, best, margin):
        return keep_ratio, keep[0], keep[1], keep[2]
    return best, best_dim, best_val, best_eq


@numba.njit(nogil=True, cache=True)
def _partition(X, idx, buf, lo, hi, dim, value, is_equal):  # pragma: no cover (compiled)
    """Reorder ``idx[lo:hi]`` stably so that the examples passing the test come first.

    Return the index where the failing ones start.
    """
    n_pass = 0
    n_fail = 0
    for i in range(lo, hi):
        x = X[idx[i], dim]
        passes = x == value if is_equal else x <= value
        if passes:
            idx[lo + n_pass] = idx[i]
            n_pass += 1
        else:
            buf[n_fail] = idx[i]
            n_fail += 1
    for i in range(n_fail):
        idx[lo + n_pass + i] = buf[i]
    return lo + n_pass


@numba.njit(nogil=True, cache=True)
def build(X, cls, n_classes, search, min_gain_ratio, old, dirty):  # noqa: N803  # pragma: no cover
    """Build a C4.5 tree over all examples, optionally reusing parts of an old tree.

    ``cls`` holds each example's output class (0 .. ``n_classes`` - 1); ``search`` is the
    build's :class:`Search`. With ``dirty`` >= 0 the build is partial, for the examples
    ``dirty ..`` (those the tree mispredicted, and any after them; the earlier ones are in
    ``old``'s leaf counts): the release's rule. Only the nodes on their paths are searched
    again: a node whose best split equals the old node's (or ties with it) keeps it, its
    children that hold none of those examples are copied from ``old`` (an
    :class:`OldTree`) without a search or a look at their examples, the others are checked
    in turn; below a split that changed, all is built anew. With ``dirty`` -1 the whole
    tree is built anew.

    Return the node arrays (feature, threshold, equal, left, right, leaf), the leaf arrays
    (leaf_n, start, class ids, counts) and the number of split searches.
    """
    n = X.shape[0]
    cap = 2 * n - 1
    feature = np.full(cap, -1, dtype=np.int64)
    threshold = np.zeros(cap)
    equal = np.zeros(cap, dtype=np.int8)
    left = np.full(cap, -1, dtype=np.int64)
    right = np.full(cap, -1, dtype=np.int64)
    leaf = np.full(cap, -1, dtype=np.int64)
    leaf_n = np.zeros(n, dtype=np.int64)
    start = np.zeros(n + 1, dtype=np.int64)
    value_ids = np.zeros(n, dtype=np.int64)
    counts = np.zeros(n)
    idx = np.arange(n)
    buf = np.empty(n, dtype=np.int64)
    # Class counts of the current node and its distinct classes (ascending), then the
    # split searches' scratch space: allocated once per build, O(n + classes), plus at
    # most HIST_CELLS histogram counts.
    total = np.zeros(n_classes, dtype=np.int64)
    node_cls = np.empty(n, dtype=np.int64)
    slot, uniq, offset = _slots(X)
    n_slots = offset[-1]
    use_hist = n_classes <= HIST_CLASSES and n_slots * n_classes <= HIST_CELLS
    hist = np.zeros(n_slots * n_classes if use_hist else 0, dtype=np.int64)
    seen = np.zeros(n_slots if use_hist else 0, dtype=np.int64)
    present = np.empty(n if use_hist else 0, dtype=np.int64)
    below = np.zeros(n_classes, dtype=np.int64)
    scratch = _sort_scratch(0 if use_hist else n, 0 if use_hist else n_classes)
    # Stack of pending nodes: node id, example range, old node id, build mode, hash key.
    s_node = np.empty(cap, dtype=np.int64)
    s_lo = np.empty(cap, dtype=np.int64)
    s_hi = np.empty(cap, dtype=np.int64)
    s_old = np.empty(cap, dtype=np.int64)
    s_mode = np.empty(cap, dtype=np.int64)
    s_key = np.empty(cap, dtype=np.uint64)
    s_node[0], s_lo[0], s_hi[0], s_key[0] = 0, 0, n, search.salt
    s_old[0], s_mode[0] = (0, _CHECK) if dirty >= 0 else (-1, _FULL)
    top = 1
    n_nodes, n_leaves, n_values, searched = 1, 0, 0, 0
    while top > 0:
        top -= 1
        node, lo, hi, at, mode = s_node[top], s_lo[top], s_hi[top], s_old[top], s_mode[top]
        key = s_key[top]
        if mode == _KEEP:  # a copy of the old subtree, numbered as a build would number it
            if old.feature[at] < 0:
                j = old.leaf[at]
                leaf[node] = n_leaves
                leaf_n[n_leaves] = old.leaf_n[j]
                for k in range(old.start[j], old.start[j + 1]):
                    value_ids[n_values] = old.value_ids[k]
                    counts[n_values] = old.counts[k]
                    n_values += 1
                n_leaves += 1
                start[n_leaves] = n_values
                continue
            feature[node], threshold[node] = old.feature[at], old.threshold[at]
            equal[node] = old.equal[at]
            left[node], right[node] = n_nodes, n_nodes + 1
            n_nodes += 2
            s_node[top], s_old[top], s_mode[top] = right[node], old.right[at], _KEEP
            s_node[top + 1], s_old[top + 1], s_mode[top + 1] = left[node], old.left[at], _KEEP
            top += 2
            continue
        n_distinct = 0
        for i in range(lo, hi):
            c = cls[idx[i]]
            if total[c] == 0:
                node_cls[n_distinct] = c
                n_distinct += 1
            total[c] += 1
        classes = node_cls[:n_distinct]
        classes.sort()
        split = False
        if n_distinct > 1:
            searched += 1
            info_all = 0.0
            for c in classes:
                p = total[c] / (hi - lo)
                info_all -= p * np.log(p)
            keep = ((old.feature[at], old.threshold[at], old.equal[at]) if mode == _CHECK
                    else (-1, 0.0, np.int8(0)))
            if use_hist:
                ratio, dim, value, is_equal = _best_split(
                    slot, uniq, offset, cls, idx, lo, hi, total, info_all, search, key, keep,
                    hist, seen, present, below,
                )
            else:
                s_total = 0.0
                for c in classes:
                    s_total += scratch.xl[total[c]]
                ratio, dim, value, is_equal = _best_split_sorted(
                    slot, uniq, offset, cls, idx, lo, hi, total, s_total, info_all, search,
                    key, keep, scratch,
                )
            split = ratio >= min_gain_ratio
        if not split:
            leaf[node] = n_leaves
            leaf_n[n_leaves] = hi - lo
            for c in classes:
                value_ids[n_values] = c
                counts[n_values] = total[c]
                n_values += 1
            n_leaves += 1
            start[n_leaves] = n_values
        for c in classes:
            total[c] = 0
        if not split:
            continue
        mid = _partition(X, idx, buf, lo, hi, dim, value, is_equal)
        feature[node], threshold[node], equal[node] = dim, value, is_equal
        left[node], right[node] = n_nodes, n_nodes + 1
        n_nodes += 2
        reuse = (
            mode == _CHECK
            and old.feature[at] == dim
            and old.threshold[at] == value
            and old.equal[at] == is_equal
        )
        # Push the right child first so that the left one is numbered and built first.
        for side, child, c_lo, c_hi, c_old in (
            (1, right[node], mid, hi, old.right[at] if reuse else -1),
            (0, left[node], lo, mid, old.left[at] if reuse else -1),
        ):
            s_node[top], s_lo[top], s_hi[top], s_old[top] = child, c_lo, c_hi, c_old
            s_key[top] = child_key(key, side)
            s_mode[top] = _FULL
            if reuse:
                s_mode[top] = _KEEP
                for i in range(c_lo, c_hi):
                    if idx[i] >= dirty:
                        s_mode[top] = _CHECK
                        break
            top += 1
    return (
        feature[:n_nodes].copy(), threshold[:n_nodes].copy(), equal[:n_nodes].copy(),
        left[:n_nodes].copy(), right[:n_nodes].copy(), leaf[:n_nodes].copy(),
        leaf_n[:n_leaves].copy(), start[: n_leaves + 1].copy(),
        value_ids[:n_values].copy(), counts[:n_values].copy(), searched,
    )


@numba.njit(nogil=True, cache=True)
def absorb(
    feature, threshold, equal, left, right, leaf, start, values, leaf_n, counts,
    X, y, error_threshold,  # noqa: N803
):  # pragma: no cover (compiled)
    """Add the examples ``X``, ``y`` to the counts of their leaves while the tree predicts them.

    An example is predicted when its output's frequency in its leaf is at least
    ``error_threshold``. Return the index of the first example that is not (the tree must
    then be rebuilt; ``leaf_n`` and ``counts`` are partly updated), or -1.
    """
    for i in range(X.shape[0]):
        j = find_leaf(feature, threshold, equal, left, right, leaf, X[i])
        hit = -1
        for k in range(start[j], start[j + 1]):
            if values[k] == y[i]:
                hit = k
                break
        if hit < 0 or counts[hit] < error_threshold * leaf_n[j]:
            return i
        counts[hit] += 1.0
        leaf_n[j] += 1
    return -1
