"""Trees in flat arrays, and the compiled walk from the root to a leaf.

A tree of ``n`` nodes is a set of parallel arrays. Node ``i`` is a leaf when
``feature[i] == -1``; then ``leaf[i]`` indexes the leaf payload. Otherwise it tests input
``feature[i]`` against ``threshold[i]``: ``x <= threshold`` when ``equal[i]`` is 0, or
``x == threshold`` when it is 1, and goes to ``left[i]`` if the test holds, else
``right[i]``. The root is node 0; children are numbered after their parent, the right one
right after the left one (``right[i] == left[i] + 1``: every builder makes them in pairs,
and the packed model relies on it).

Leaf payloads:
- discrete trees (C4.5, stump): leaf ``j`` holds the outputs
  ``values[start[j]:start[j+1]]`` seen there with their ``counts``;
- linear trees (M5, linear splits): leaf ``j`` predicts ``coef[j, :-1] @ x + coef[j, -1]``.
``leaf_n[j]`` is the number of training examples that reached leaf ``j``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from rl_agent.models.model import Change


def _ints(*values: int) -> np.ndarray:
    return np.array(values, dtype=np.int64)


@dataclass
class FlatTree:
    """One tree; see the module docstring for the meaning of each array."""

    feature: np.ndarray = field(default_factory=lambda: _ints(-1))
    threshold: np.ndarray = field(default_factory=lambda: np.zeros(1))
    equal: np.ndarray = field(default_factory=lambda: np.zeros(1, dtype=np.int8))
    left: np.ndarray = field(default_factory=lambda: _ints(-1))
    right: np.ndarray = field(default_factory=lambda: _ints(-1))
    leaf: np.ndarray = field(default_factory=lambda: _ints(0))
    leaf_n: np.ndarray = field(default_factory=lambda: _ints(0))
    start: np.ndarray = field(default_factory=lambda: _ints(0, 0))
    values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    counts: np.ndarray = field(default_factory=lambda: np.zeros(0))
    coef: np.ndarray = field(default_factory=lambda: np.zeros((1, 1)))

    @property
    def n_nodes(self) -> int:
        """Number of nodes (leaves included)."""
        return int(self.feature.size)

    @property
    def n_leaves(self) -> int:
        """Number of leaves."""
        return int(self.leaf_n.size)

    @property
    def nbytes(self) -> int:
        """Bytes held by the arrays."""
        return sum(getattr(self, name).nbytes for name in self.__dataclass_fields__)

    def copy(self) -> FlatTree:
        """Return an independent copy."""
        return FlatTree(**{name: getattr(self, name).copy() for name in self.__dataclass_fields__})

    def counts_only_differ(self, other: FlatTree | None) -> bool:
        """Return True if ``other`` shares this tree's nodes and outcomes (the same arrays).

        Such trees differ at most in their counts: an example absorbed into its leaf
        replaces a tree by one with new ``leaf_n`` and ``counts`` and the rest shared.
        """
        return (other is not None and other.feature is self.feature
                and other.threshold is self.threshold and other.start is self.start
                and other.values is self.values and other.coef is self.coef)

    def find_leaf(self, x: np.ndarray) -> int:
        """Return the index of the leaf that ``x`` reaches."""
        return int(
            find_leaf(self.feature, self.threshold, self.equal, self.left, self.right, self.leaf, x)
        )


@numba.njit(nogil=True, cache=True)
def find_leaf(feature, threshold, equal, left, right, leaf, x):  # pragma: no cover (compiled)
    """Walk from the root to the leaf that ``x`` reaches; return the leaf's index."""
    node = 0
    while feature[node] >= 0:
        value = x[feature[node]]
        if equal[node]:
            goes_left = value == threshold[node]
        else:
            goes_left = value <= threshold[node]
        node = left[node] if goes_left else right[node]
    return leaf[node]


def tree_change(
    new: FlatTree,
    old: FlatTree,
    *,
    linear: bool,
    lo: np.ndarray,
    hi: np.ndarray,
    tol: float,
    count_cap: int,
    threshold: bool = False,
) -> Change:
    """Return how the predictions of tree ``new`` may differ from those of ``old``.

    The trees are compared as functions over the box ``[lo, hi]`` of inputs (infinite
    bounds allowed for discrete trees), whatever their shapes: every pair of leaves whose
    regions can both hold an input is compared. Discrete leaves differ when some output's
    probability moves by more than ``tol``; linear leaves when their models can differ by
    more than ``tol`` somewhere in the region both leaves share (bounded through the
    region's box). Regions are tracked as intervals per input; an ``x != v`` side of an
    equality test keeps its interval, so a region may hold inputs no tree sends there,
    which can only report a change where there is none, never miss one.

    Returns:
        ``Change.OUTCOMES`` if predictions may differ; else ``Change.CONFIDENCE`` if some
        region's leaf counts, capped at ``count_cap`` (> 0), differ (with ``threshold``:
        if a count reaches ``count_cap`` in one tree and not in the other); else
        ``Change.NONE``.
    """
    if new.counts_only_differ(old):  # compare leaf by leaf, without tracking regions
        return Change(_leafwise_change(new.leaf_n, new.counts, old.leaf_n, old.counts,
                                       new.start, linear, tol, count_cap, threshold))
    code = _tree_change(
        new.feature, new.threshold, new.equal, new.left, new.right, new.leaf, new.leaf_n,
        new.start, new.values, new.counts, new.coef,
        old.feature, old.threshold, old.equal, old.left, old.right, old.leaf, old.leaf_n,
        old.start, old.values, old.counts, old.coef,
        linear, lo, hi, tol, count_cap, threshold,
    )
    return Change(code)


@numba.njit(nogil=True, cache=True)
def _leafwise_change(
    a_leaf_n, a_counts, b_leaf_n, b_counts, start, linear, tol, count_cap, threshold
):  # pragma: no cover (compiled)
    """:func:`tree_change` of two trees that differ in their counts only; return an int.

    Both have the same nodes and leaf outcomes (``start`` of both, the same values): leaf
    ``j`` of one is leaf ``j`` of the other. Linear leaves then predict the same; discrete
    leaves differ when an outcome's frequency moves by more than ``tol``.
    """
    counts_differ = False
    for j in range(a_leaf_n.size):
        if not linear:
            a_total = 0.0
            b_total = 0.0
            for k in range(start[j], start[j + 1]):
                a_total += a_counts[k]
                b_total += b_counts[k]
            for k in range(start[j], start[j + 1]):
                if abs(a_counts[k] / a_total - b_counts[k] / b_total) > tol:
                    return 1
        counts_differ |= _counts_differ(a_leaf_n[j], b_leaf_n[j], count_cap, threshold)
    return 2 if counts_differ else 0


@numba.njit(nogil=True, cache=True, inline="always")
def _counts_differ(n_a, n_b, count_cap, threshold):  # pragma: no cover (compiled)
    """Return True if two leaf counts differ below ``count_cap`` (see :func:`tree_change`).

    With ``threshold``: if one reaches ``count_cap`` and the other does not; ``count_cap``
    0: never.
    """
    if count_cap <= 0:
        return False
    if threshold:
        return (n_a >= count_cap) != (n_b >= count_cap)
    return min(n_a, count_cap) != min(n_b, count_cap)


@numba.njit(nogil=True, cache=True)
def _depth(feature, left, right):  # pragma: no cover (compiled)
    """Return the number of nodes on the longest root-to-leaf path."""
    n = feature.size
    depth = np.zeros(n, dtype=np.int64)
    depth[0] = 1
    deepest = 1
    for node in range(n):  # children are numbered after their parent
        if feature[node] >= 0:
            depth[left[node]] = depth[node] + 1
            depth[right[node]] = depth[node] + 1
            deepest = max(deepest, depth[node] + 1)
    return deepest


@numba.njit(nogil=True, cache=True)
def _narrow(lo, hi, lo_open, hi_open, src, dst, dim, value, is_equal, passes):  # pragma: no cover
    """Copy region ``src`` to ``dst`` narrowed by one test's outcome; return False if empty.

    A region holds, per input, the interval from ``lo`` to ``hi`` (each end open or closed).
    """
    for j in range(lo.shape[1]):
        lo[dst, j] = lo[src, j]
        hi[dst, j] = hi[src, j]
        lo_open[dst, j] = lo_open[src, j]
        hi_open[dst, j] = hi_open[src, j]
    a, b = lo[src, dim], hi[src, dim]
    a_open, b_open = lo_open[src, dim], hi_open[src, dim]
    holds_value = (a < value or (a == value and not a_open)) and (
        value < b or (value == b and not b_open)
    )
    if is_equal:
        if passes:
            if not holds_value:
                return False
            lo[dst, dim] = value
            hi[dst, dim] = value
            lo_open[dst, dim] = False
            hi_open[dst, dim] = False
            return True
        # x != value: the interval stays (it only loses a point), unless it is that point
        return not (a == value and b == value)
    if passes:  # x <= value
        if value < b:
            hi[dst, dim] = value
            hi_open[dst, dim] = False
    elif value >= a:  # x > value
        lo[dst, dim] = value
        lo_open[dst, dim] = True
    c, d = lo[dst, dim], hi[dst, dim]
    return c < d or (c == d and not lo_open[dst, dim] and not hi_open[dst, dim])


@numba.njit(nogil=True, cache=True)
def _discrete_gap(
    a_lo, a_hi, a_values, a_counts, b_lo, b_hi, b_values, b_counts
):  # pragma: no cover (compiled)
    """Return the largest probability difference of any output between two discrete leaves."""
    a_total = 0.0
    for k in range(a_lo, a_hi):
        a_total += a_counts[k]
    b_total = 0.0
    for k in range(b_lo, b_hi):
        b_total += b_counts[k]
    gap = 0.0
    for k in range(a_lo, a_hi):
        q = 0.0
        for kk in range(b_lo, b_hi):
            if b_values[kk] == a_values[k]:
                q = b_counts[kk] / b_total
        gap = max(gap, abs(a_counts[k] / a_total - q))
    for kk in range(b_lo, b_hi):
        found = False
        for k in range(a_lo, a_hi):
            if a_values[k] == b_values[kk]:
                found = True
        if not found:
            gap = max(gap, b_counts[kk] / b_total)
    return gap


@numba.njit(nogil=True, cache=True)
def _linear_gap(a_coef, b_coef, lo, hi, region):  # pragma: no cover (compiled)
    """Return a bound of |difference of two linear models| over a region's box."""
    d = a_coef.size - 1
    centre = a_coef[d] - b_coef[d]
    spread = 0.0
    for j in range(d):
        delta = a_coef[j] - b_coef[j]
        if delta != 0.0:
            width = hi[region, j] - lo[region, j]
            if not np.isfinite(width):
                return np.inf
            centre += delta * 0.5 * (lo[region, j] + hi[region, j])
            spread += abs(delta) * 0.5 * width
    return abs(centre) + spread


@numba.njit(nogil=True, cache=True)
def _tree_change(
    a_feature, a_threshold, a_equal, a_left, a_right, a_leaf, a_leaf_n, a_start, a_values,
    a_counts, a_coef,
    b_feature, b_threshold, b_equal, b_left, b_right, b_leaf, b_leaf_n, b_start, b_values,
    b_counts, b_coef,
    linear, box_lo, box_hi, tol, count_cap, threshold,
):  # pragma: no cover (compiled)
    """:func:`tree_change` over the arrays of both trees; return the change as an int."""
    d = box_lo.size
    cap = _depth(a_feature, a_left, a_right) + _depth(b_feature, b_left, b_right) + 1
    lo = np.empty((cap, d))
    hi = np.empty((cap, d))
    lo_open = np.zeros((cap, d), dtype=np.bool_)
    hi_open = np.zeros((cap, d), dtype=np.bool_)
    s_a = np.empty(cap, dtype=np.int64)
    s_b = np.empty(cap, dtype=np.int64)
    lo[0] = box_lo
    hi[0] = box_hi
    s_a[0], s_b[0] = 0, 0
    top = 1
    counts_differ = False
    while top > 0:
        top -= 1
        na, nb = s_a[top], s_b[top]
        fa, fb = a_feature[na], b_feature[nb]
        if fa < 0 and fb < 0:
            ja, jb = a_leaf[na], b_leaf[nb]
            if linear:
                gap = _linear_gap(a_coef[ja], b_coef[jb], lo, hi, top)
            else:
                gap = _discrete_gap(a_start[ja], a_start[ja + 1], a_values, a_counts,
                                    b_start[jb], b_start[jb + 1], b_values, b_counts)
            if gap > tol:
                return 1
            counts_differ |= _counts_differ(a_leaf_n[ja], b_leaf_n[jb], count_cap, threshold)
            continue
        # Split on the test of ``a`` (or of ``b`` once ``a`` is at a leaf); when both
        # nodes hold the same test, both descend together.
        split_a = fa >= 0
        if split_a:
            dim, value, is_eq = fa, a_threshold[na], a_equal[na]
        else:
            dim, value, is_eq = fb, b_threshold[nb], b_equal[nb]
        both = split_a and fb == fa and b_threshold[nb] == value and b_equal[nb] == is_eq
        src = top
        # The two sides, each into its own slot above the region being split (the region
        # of slot ``src`` is read by both narrowings, so the failing side is built first
        # into ``src + 1`` and the passing side then overwrites ``src``).
        fail_ok = _narrow(lo, hi, lo_open, hi_open, src, src + 1, dim, value, is_eq, False)
        pass_ok = _narrow(lo, hi, lo_open, hi_open, src, src, dim, value, is_eq, True)
        child_a_pass = a_left[na] if split_a else na
        child_a_fail = a_right[na] if split_a else na
        if split_a and not both:
            child_b_pass, child_b_fail = nb, nb
        else:
            child_b_pass, child_b_fail = b_left[nb], b_right[nb]
        if pass_ok and fail_ok:
            s_a[top], s_b[top] = child_a_pass, child_b_pass
            s_a[top + 1], s_b[top + 1] = child_a_fail, child_b_fail
            top += 2
        elif pass_ok:
            s_a[top], s_b[top] = child_a_pass, child_b_pass
            top += 1
        elif fail_ok:
            _copy_region(lo, hi, lo_open, hi_open, src + 1, top)
            s_a[top], s_b[top] = child_a_fail, child_b_fail
            top += 1
    return 2 if counts_differ else 0


@numba.njit(nogil=True, cache=True)
def _copy_region(lo, hi, lo_open, hi_open, src, dst):  # pragma: no cover (compiled)
    for j in range(lo.shape[1]):
        lo[dst, j] = lo[src, j]
        hi[dst, j] = hi[src, j]
        lo_open[dst, j] = lo_open[src, j]
        hi_open[dst, j] = hi_open[src, j]
