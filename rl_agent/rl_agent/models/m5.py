"""M5 model trees: standard-deviation-reduction splits, pruning to linear leaves.

After Quinlan's M5 and Wang and Witten's M5', as the release's ``M5Tree`` implements it.
A build grows the tree top-down with ``x <= v`` splits that most reduce the standard
deviation of the outputs, then walks it bottom-up: at every decision node a least-squares
linear model is fitted and replaces the subtree when its size-penalised error is not worse.
The tree is rebuilt only when a new example is not predicted exactly (otherwise only its
leaf's count grows).

The compiled helpers here (linear fits, flattening, the predicting walk) are shared with
:mod:`rl_agent.models.linear_splits`.
"""

from __future__ import annotations

from dataclasses import replace

import numba
import numpy as np

from rl_agent.models.flat_tree import FlatTree
from rl_agent.models.learner import TreeLearner
from rl_agent.models.model import TOLERANCE
from rl_common.seeding import SeedLike

#: A split must reduce the output's standard deviation by this fraction of its range.
MIN_SDR_FRACTION = 1e-4
#: At most this many evenly spaced split candidates per input dimension.
MAX_CANDIDATES = 100
#: Eigenvalues of the standardised Gram matrix below this fraction of the largest are
#: treated as zero (collinear inputs, such as one-hot actions, get a minimum-norm fit).
_EIG_CUTOFF = 1e-10


class LinearTreeLearner(TreeLearner):
    """A tree learner with linear leaves predicting one continuous output (M5, linear splits).

    Args:
        n_inputs: length of every input vector.
        output_range: range of the output (the feature's or the reward's); a zero range is
            treated as 1. A rebuilt tree is a change when its prediction can move by more
            than ``TOLERANCE * output_range``.
        input_bounds: ``(minima, maxima)`` of the inputs queries may take (the factored
            model's feature ranges and one-hot bounds); trees are compared over the box of
            these and of the training inputs (without them, of the training inputs only:
            the linear leaves extrapolate beyond them).
        feat_pct: probability of skipping each split candidate, redrawn every build.
        seed: random stream for the candidate skipping.

    Raises:
        ValueError: if ``output_range`` is negative or not finite, or the bounds do not
            have ``n_inputs`` values each.
    """

    discrete = False

    def __init__(
        self,
        n_inputs: int,
        *,
        output_range: float = 1.0,
        input_bounds: tuple[np.ndarray, np.ndarray] | None = None,
        feat_pct: float = 0.0,
        seed: SeedLike = None,
    ) -> None:
        super().__init__(n_inputs, feat_pct=feat_pct, seed=seed)
        self.output_range = checked_range(output_range)
        self._tolerance = TOLERANCE * self.output_range
        if input_bounds is None:
            self._bounds = (np.full(n_inputs, np.inf), np.full(n_inputs, -np.inf))
        else:
            lo, hi = (np.asarray(b, dtype=np.float64) for b in input_bounds)
            if lo.shape != (n_inputs,) or hi.shape != (n_inputs,):
                raise ValueError(
                    f"input_bounds must hold {n_inputs} minima and maxima, got "
                    f"{lo.shape} and {hi.shape}"
                )
            self._bounds = (lo, hi)

    def _change_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the box of the input bounds and of the training inputs so far."""
        lo, hi = self._bounds
        return np.minimum(lo, self.seen_lo), np.maximum(hi, self.seen_hi)

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the leaf's linear prediction for ``x`` with probability 1.

        Before any training both arrays are empty.

        Raises:
            ValueError: if ``x`` does not have ``n_inputs`` finite values.
        """
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.n_inputs,):
            raise ValueError(f"expected an input of shape ({self.n_inputs},), got {x.shape}")
        if self.n_examples == 0:
            if not np.isfinite(x).all():
                raise ValueError("inputs must be finite")
            return np.zeros(0), np.zeros(0)
        t = self.tree
        value = _predict(t.feature, t.threshold, t.left, t.right, t.leaf, t.coef, x)
        if not np.isfinite(value):
            raise ValueError("inputs must be finite")
        return np.array([value]), np.ones(1)


class M5Tree(LinearTreeLearner):
    """An M5 model tree predicting one continuous output with probability 1.

    Args:
        n_inputs: length of every input vector.
        output_range: range of the output (the feature's or the reward's); splits must
            reduce the standard deviation by ``1e-4 * output_range``. A zero range is
            treated as 1.
        input_bounds: see :class:`LinearTreeLearner`.
        all_features: fit each node's linear model on all inputs (the release's default),
            else only on the inputs used by the subtree it may replace.
        feat_pct: probability of skipping each split candidate, redrawn every build.
        seed: random stream for the candidate skipping.

    Raises:
        ValueError: as :class:`LinearTreeLearner`.
    """

    def __init__(
        self,
        n_inputs: int,
        *,
        output_range: float = 1.0,
        input_bounds: tuple[np.ndarray, np.ndarray] | None = None,
        all_features: bool = True,
        feat_pct: float = 0.0,
        seed: SeedLike = None,
    ) -> None:
        super().__init__(
            n_inputs, output_range=output_range, input_bounds=input_bounds, feat_pct=feat_pct,
            seed=seed,
        )
        self.min_sdr = MIN_SDR_FRACTION * self.output_range
        self.all_features = all_features

    def _learn(self, first: int) -> bool:
        new = self.data.rows_from(first)
        if first > 0 and not mispredicted(self.tree, new, self.data.y[first:]):
            self.tree = with_counts(self.tree, new)
            return True
        arrays = build_m5(
            self.data.X,
            self.data.y,
            self.data.order(),  # presorted once per store, for all its trees
            self.min_sdr,
            self.all_features,
            self.feat_pct,
            build_seed(self.rng, self.feat_pct),
        )
        self.tree = flat_linear_tree(*arrays)
        self.rebuilds += 1
        return True


def checked_range(output_range: float) -> float:
    """Return ``output_range``, or 1 if it is zero.

    Raises:
        ValueError: if it is negative or not finite.
    """
    if not np.isfinite(output_range) or output_range < 0.0:
        raise ValueError(f"output_range must be finite and >= 0, got {output_range}")
    return float(output_range) if output_range > 0.0 else 1.0


def build_seed(rng: np.random.Generator, feat_pct: float) -> int:
    """Draw the seed of one build's compiled random stream (0 when nothing is random)."""
    return int(rng.integers(2**31 - 1)) if feat_pct > 0.0 else 0


def mispredicted(tree: FlatTree, X: np.ndarray, y: np.ndarray) -> bool:  # noqa: N803
    """Return True if the linear tree predicts any of the examples with a nonzero error."""
    return bool(
        _any_error(tree.feature, tree.threshold, tree.left, tree.right, tree.leaf, tree.coef, X, y)
    )


def with_counts(tree: FlatTree, X: np.ndarray) -> FlatTree:  # noqa: N803
    """Return a copy of ``tree`` whose leaf counts include the examples ``X``.

    A linear tree that predicts new examples exactly is not rebuilt, but its leaves hold
    them: the counts say how much data a prediction rests on (the factored model's known
    flag, a single tree's confidence).
    """
    leaf_n = tree.leaf_n.copy()
    for x in X:
        leaf_n[tree.find_leaf(x)] += 1
    return replace(tree, leaf_n=leaf_n)


def flat_linear_tree(
    feature: np.ndarray,
    threshold: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    leaf: np.ndarray,
    leaf_n: np.ndarray,
    coef: np.ndarray,
) -> FlatTree:
    """Wrap compacted node arrays into a :class:`FlatTree` with linear leaves."""
    n_leaves = leaf_n.size
    return FlatTree(
        feature=feature,
        threshold=threshold,
        equal=np.zeros(feature.size, dtype=np.int8),
        left=left,
        right=right,
        leaf=leaf,
        leaf_n=leaf_n,
        start=np.zeros(n_leaves + 1, dtype=np.int64),
        values=np.zeros(0),
        counts=np.zeros(0),
        coef=coef,
    )


# --- compiled code -------------------------------------------------------------------------


@numba.njit(nogil=True, cache=True)
def _leaf_value(feature, threshold, left, right, leaf, coef, x):  # pragma: no cover
    node = 0
    while feature[node] >= 0:
        node = left[node] if x[feature[node]] <= threshold[node] else right[node]
    j = leaf[node]
    d = x.size
    value = coef[j, d]
    for i in range(d):
        if coef[j, i] != 0.0:
            value += coef[j, i] * x[i]
    return value


@numba.njit(nogil=True, cache=True)
def _predict(feature, threshold, left, right, leaf, coef, x):  # pragma: no cover
    """Return the prediction for ``x``, or NaN if ``x`` has a value that is not finite."""
    for i in range(x.size):
        if not np.isfinite(x[i]):
            return np.nan
    return _leaf_value(feature, threshold, left, right, leaf, coef, x)


@numba.njit(nogil=True, cache=True)
def _any_error(feature, threshold, left, right, leaf, coef, X, y):  # noqa: N803  # pragma: no cover
    for r in range(y.size):
        if _leaf_value(feature, threshold, left, right, leaf, coef, X[r]) != y[r]:
            return True
    return False


@numba.njit(nogil=True, cache=True)
def _solve_scaled(gram, rhs):  # pragma: no cover (compiled)
    """Return the minimum-norm least-squares coefficients from centred normal equations.

    ``gram`` (lower triangle filled; overwritten) and ``rhs`` (overwritten) are the centred
    cross-products of the inputs and with the output. Columns are scaled to unit norm and
    eigenvalues below ``_EIG_CUTOFF`` of the largest are dropped, so collinear inputs (the
    one-hot actions) get finite coefficients.
    """
    k = rhs.size
    scale = np.empty(k)
    for a in range(k):
        scale[a] = np.sqrt(gram[a, a]) if gram[a, a] > 0.0 else 1.0
    for a in range(k):
        rhs[a] /= scale[a]
        for b in range(a + 1):
            gram[a, b] /= scale[a] * scale[b]
            gram[b, a] = gram[a, b]
    eigval, eigvec = np.linalg.eigh(gram)
    cutoff = _EIG_CUTOFF * eigval[-1]
    proj = eigvec.T @ rhs
    for e in range(k):
        proj[e] = proj[e] / eigval[e] if eigval[e] > cutoff else 0.0
    beta = eigvec @ proj
    for a in range(k):
        beta[a] /= scale[a]
    return beta


@numba.njit(nogil=True, cache=True)
def fit_linear(X, y, rows, mask, coef):  # noqa: N803  # pragma: no cover
    """Least-squares fit of ``y[rows]`` on the masked inputs of ``X[rows]``, into ``coef``.

    ``coef[:d]`` receives the input coefficients (0 for unmasked inputs and inputs constant
    over the rows) and ``coef[d]`` the intercept. Collinear inputs get the minimum-norm
    solution. Returns ``(sum of absolute residuals, number of nonzero coefficients)``.
    """
    n = rows.size
    d = X.shape[1]
    coef[:] = 0.0
    y_mean = 0.0
    for r in rows:
        y_mean += y[r]
    y_mean /= n
    used = np.zeros(d, dtype=np.int64)
    k = 0
    for j in range(d):
        if not mask[j]:
            continue
        first = X[rows[0], j]
        for r in rows:
            if X[r, j] != first:
                used[k] = j
                k += 1
                break
    coef[d] = y_mean
    n_coef = 0
    if k > 0:
        used = used[:k]
        mean = np.zeros(k)
        for r in rows:
            for a in range(k):
                mean[a] += X[r, used[a]]
        mean /= n
        gram = np.zeros((k, k))
        rhs = np.zeros(k)
        xc = np.zeros(k)
        for r in rows:
            for a in range(k):
                xc[a] = X[r, used[a]] - mean[a]
            yc = y[r] - y_mean
            for a in range(k):
                rhs[a] += xc[a] * yc
                for b in range(a + 1):
                    gram[a, b] += xc[a] * xc[b]
        beta = _solve_scaled(gram, rhs)
        for a in range(k):
            c = beta[a]
            coef[used[a]] = c
            coef[d] -= c * mean[a]
            if c != 0.0:
                n_coef += 1
    return _abs_error(X, y, rows, coef), n_coef


@numba.njit(nogil=True, cache=True)
def _abs_error(X, y, rows, coef):  # noqa: N803  # pragma: no cover
    """Return the sum over ``rows`` of |y - the linear model ``coef``'s prediction|."""
    d = X.shape[1]
    err = 0.0
    for r in rows:
        pred = coef[d]
        for j in range(d):
            if coef[j] != 0.0:
                pred += coef[j] * X[r, j]
        err += abs(y[r] - pred)
    return err


@numba.njit(nogil=True, cache=True)
def _fit_from_sums(X, y, rows, mask, x_min, x_max, prod, sums, shift, gram, coef):  # noqa: N803  # pragma: no cover
    """:func:`fit_linear` from the rows' sums of shifted (inputs, output) and their products.

    ``prod[a, b]`` (``b <= a``) and ``sums[a]`` sum ``z[a] * z[b]`` and ``z[a]`` over the
    rows, ``z`` being the row's inputs and output minus ``shift``; ``x_min`` and ``x_max``
    bound each input over the rows. ``gram`` is a ``(d, d)`` scratch array.
    """
    n = rows.size
    d = X.shape[1]
    coef[:] = 0.0
    used = np.empty(d, dtype=np.int64)
    k = 0
    for j in range(d):
        if mask[j] and x_min[j] != x_max[j]:
            used[k] = j
            k += 1
    y_mean = shift[d] + sums[d] / n
    coef[d] = y_mean
    n_coef = 0
    if k > 0:
        rhs = np.empty(k)
        g = gram[:k, :k]
        for a in range(k):
            ja = used[a]
            rhs[a] = prod[d, ja] - sums[ja] * sums[d] / n
            for b in range(a + 1):
                jb = used[b]
                g[a, b] = prod[ja, jb] - sums[ja] * sums[jb] / n
        beta = _solve_scaled(g, rhs)
        for a in range(k):
            c = beta[a]
            coef[used[a]] = c
            coef[d] -= c * (shift[used[a]] + sums[used[a]] / n)
            if c != 0.0:
                n_coef += 1
    return _abs_error(X, y, rows, coef), n_coef


@numba.njit(nogil=True, cache=True)
def candidates(sorted_values):  # pragma: no cover
    """Return the split values ``v`` (for ``x <= v``) of one dimension, ascending.

    The unique values except the largest, or, when there are more than ``MAX_CANDIDATES``
    unique values, that many evenly spaced values from the minimum up (the maximum
    excluded).
    """
    lo = sorted_values[0]
    hi = sorted_values[-1]
    n_unique = 1
    for i in range(1, sorted_values.size):
        if sorted_values[i] != sorted_values[i - 1]:
            n_unique += 1
    if n_unique > MAX_CANDIDATES:
        step = (hi - lo) / MAX_CANDIDATES
        out = np.empty(MAX_CANDIDATES)
        m = 0
        for c in range(MAX_CANDIDATES):
            v = lo + c * step
            if v < hi:
                out[m] = v
                m += 1
        return out[:m]
    out = np.empty(n_unique - 1)
    m = 0
    for i in range(1, sorted_values.size):
        if sorted_values[i] != sorted_values[i - 1]:
            out[m] = sorted_values[i - 1]
            m += 1
    return out


@numba.njit(nogil=True, cache=True)
def partition(X, idx, lo, hi, dim, value, buf):  # noqa: N803  # pragma: no cover
    """Stably reorder ``idx[lo:hi]`` so rows with ``x[dim] <= value`` come first; return mid."""
    m = 0
    for i in range(lo, hi):
        if X[idx[i], dim] <= value:
            buf[m] = idx[i]
            m += 1
    mid = lo + m
    for i in range(lo, hi):
        if X[idx[i], dim] > value:
            buf[m] = idx[i]
            m += 1
    idx[lo:hi] = buf[: hi - lo]
    return mid


@numba.njit(nogil=True, cache=True)
def compact(is_leaf, feature, threshold, left, right, lo, hi, coef, n_nodes):  # pragma: no cover
    """Return the flat arrays of the tree reachable from node 0 of a build's node arrays.

    Returns ``(feature, threshold, left, right, leaf, leaf_n, coef)`` as in
    :class:`~rl_agent.models.flat_tree.FlatTree`, nodes in depth-first order.
    """
    out_feature = np.empty(n_nodes, dtype=np.int64)
    out_threshold = np.zeros(n_nodes)
    out_left = np.full(n_nodes, -1, dtype=np.int64)
    out_right = np.full(n_nodes, -1, dtype=np.int64)
    out_leaf = np.full(n_nodes, -1, dtype=np.int64)
    leaf_n = np.empty(n_nodes, dtype=np.int64)
    out_coef = np.empty((n_nodes, coef.shape[1]))
    stack = np.empty(n_nodes, dtype=np.int64)
    slot = np.empty(n_nodes, dtype=np.int64)
    stack[0] = 0
    slot[0] = 0
    top = 1
    count = 1
    leaves = 0
    while top > 0:
        top -= 1
        node = stack[top]
        s = slot[top]
        if is_leaf[node]:
            out_feature[s] = -1
            out_leaf[s] = leaves
            leaf_n[leaves] = hi[node] - lo[node]
            out_coef[leaves] = coef[node]
            leaves += 1
            continue
        out_feature[s] = feature[node]
        out_threshold[s] = threshold[node]
        out_left[s] = count
        out_right[s] = count + 1
        stack[top] = right[node]
        slot[top] = count + 1
        stack[top + 1] = left[node]
        slot[top + 1] = count
        top += 2
        count += 2
    return (
        out_feature[:count].copy(),
        out_threshold[:count].copy(),
        out_left[:count].copy(),
        out_right[:count].copy(),
        out_leaf[:count].copy(),
        leaf_n[:leaves].copy(),
        out_coef[:leaves].copy(),
    )


@numba.njit(nogil=True, cache=True)
def _sd(total, total_sq, n):  # pragma: no cover
    mean = total / n
    return np.sqrt(max((total_sq - total * mean) / n, 0.0))


@numba.njit(nogil=True, cache=True)
def _best_sdr_split(X, y, order, lo, hi, feat_pct, cum, cum_sq):  # noqa: N803  # pragma: no cover
    """Return ``(sdr, dim, value)`` of the best ``x <= value`` split of a node (dim -1: none).

    ``order[j, lo:hi]`` holds the node's rows sorted by input ``j``; the candidates are those
    of :func:`candidates`, drawn (and skipped with probability ``feat_pct``) in the same order.
    ``cum`` and ``cum_sq`` are scratch arrays of at least ``hi - lo + 1`` values.
    """
    n = hi - lo
    total = 0.0
    total_sq = 0.0
    for i in range(lo, hi):
        v = y[order[0, i]]
        total += v
        total_sq += v * v
    sd = _sd(total, total_sq, n)
    best_sdr = -1.0
    best_dim = -1
    best_value = 0.0
    for dim in range(X.shape[1]):
        rows = order[dim, lo:hi]
        x_lo = X[rows[0], dim]
        x_hi = X[rows[n - 1], dim]
        if x_lo == x_hi:
            continue
        cum[0] = 0.0
        cum_sq[0] = 0.0
        n_unique = 1
        for i in range(n):
            v = y[rows[i]]
            cum[i + 1] = cum[i] + v
            cum_sq[i + 1] = cum_sq[i] + v * v
            if i > 0 and X[rows[i], dim] != X[rows[i - 1], dim]:
                n_unique += 1
        if n_unique > MAX_CANDIDATES:
            step = (x_hi - x_lo) / MAX_CANDIDATES
            p = 0
            for c in range(MAX_CANDIDATES):
                value = x_lo + c * step
                if not value < x_hi:
                    continue
                if feat_pct > 0.0 and np.random.random() < feat_pct:
                    continue
                while X[rows[p], dim] <= value:
                    p += 1
                sdr = _sdr_at(sd, total, total_sq, cum, cum_sq, n, p)
                if sdr > best_sdr:
                    best_sdr = sdr
                    best_dim = dim
                    best_value = value
        else:
            for p in range(1, n):
                prev = X[rows[p - 1], dim]
                if X[rows[p], dim] == prev:
                    continue
                if feat_pct > 0.0 and np.random.random() < feat_pct:
                    continue
                sdr = _sdr_at(sd, total, total_sq, cum, cum_sq, n, p)
                if sdr > best_sdr:
                    best_sdr = sdr
                    best_dim = dim
                    best_value = prev
    return best_sdr, best_dim, best_value


@numba.njit(nogil=True, cache=True)
def _sdr_at(sd, total, total_sq, cum, cum_sq, n, p):  # pragma: no cover
    """Return the standard deviation reduction of splitting sorted outputs after ``p`` rows."""
    sd_left = _sd(cum[p], cum_sq[p], p)
    sd_right = _sd(total - cum[p], total_sq - cum_sq[p], n - p)
    return sd - (p * sd_left + (n - p) * sd_right) / n


@numba.njit(nogil=True, cache=True)
def _partition_sorted(X, order, lo, hi, dim, value, buf, goes_left):  # noqa: N803  # pragma: no cover
    """Stably split every ``order[j, lo:hi]`` so rows with ``x[dim] <= value`` come first."""
    for i in range(lo, hi):
        r = order[0, i]
        goes_left[r] = X[r, dim] <= value
    for j in range(order.shape[0]):
        m = lo
        k = 0
        for i in range(lo, hi):
            r = order[j, i]
            if goes_left[r]:
                order[j, m] = r
                m += 1
            else:
                buf[k] = r
                k += 1
        order[j, m:hi] = buf[:k]


@numba.njit(nogil=True, cache=True)
def _error_factor(n, n_params):  # pragma: no cover
    """Return M5's penalty ``(n + v) / (n - v)`` with the denominator floored at 0.5."""
    denom = n - n_params
    if denom < 1:
        denom = 0.5
    return (n + n_params) / denom


@numba.njit(nogil=True, cache=True)
def build_m5(X, y, order, min_sdr, all_features, feat_pct, seed):  # noqa: N803  # pragma: no cover
    """Build and prune an M5 tree on all examples; return :func:`compact`'s arrays.

    ``order`` is a ``(d, n)`` integer array whose row ``j`` lists the examples sorted by
    input ``j`` (``np.argsort(X, axis=0).T``); it is reordered in place.
    """
    if feat_pct > 0.0:
        np.random.seed(seed)
    n, d = X.shape
    cap = 2 * n
    is_leaf = np.ones(cap, dtype=np.bool_)
    feature = np.full(cap, -1, dtype=np.int64)
    threshold = np.zeros(cap)
    left = np.full(cap, -1, dtype=np.int64)
    right = np.full(cap, -1, dtype=np.int64)
    lo = np.zeros(cap, dtype=np.int64)
    hi = np.zeros(cap, dtype=np.int64)
    coef = np.zeros((cap, d + 1))
    idx = np.arange(n)
    buf = np.empty(n, dtype=np.int64)
    pred = np.empty(n)
    cum = np.empty(n + 1)
    goes_left = np.empty(n, dtype=np.bool_)
    cum_sq = np.empty(n + 1)
    hi[0] = n
    n_nodes = 1
    stack = np.empty(cap, dtype=np.int64)
    stack[0] = 0
    top = 1
    # Grow: split while the outputs differ and a split reduces their spread enough.
    while top > 0:
        top -= 1
        node = stack[top]
        rows = idx[lo[node] : hi[node]]
        same = True
        for r in rows:
            if y[r] != y[rows[0]]:
                same = False
                break
        if same:
            coef[node, d] = y[rows[0]]
            pred[lo[node] : hi[node]] = y[rows[0]]
            continue
        sdr, dim, value = _best_sdr_split(X, y, order, lo[node], hi[node], feat_pct, cum, cum_sq)
        if dim < 0 or sdr < min_sdr:
            mean = 0.0
            for r in rows:
                mean += y[r]
            mean /= rows.size
            coef[node, d] = mean
            pred[lo[node] : hi[node]] = mean
            continue
        mid = partition(X, idx, lo[node], hi[node], dim, value, buf)
        _partition_sorted(X, order, lo[node], hi[node], dim, value, buf, goes_left)
        is_leaf[node] = False
        feature[node] = dim
        threshold[node] = value
        left[node] = n_nodes
        right[node] = n_nodes + 1
        lo[n_nodes], hi[n_nodes] = lo[node], mid
        lo[n_nodes + 1], hi[n_nodes + 1] = mid, hi[node]
        stack[top] = n_nodes + 1
        stack[top + 1] = n_nodes
        top += 2
        n_nodes += 2
    # Prune bottom-up (children have higher numbers than their parent). Every node's sums
    # of products of its (inputs, output), shifted by the overall means, come from its
    # children's, so each linear fit costs O(d^2) plus one residual pass.
    shift = np.zeros(d + 1)
    for r in range(n):
        for j in range(d):
            shift[j] += X[r, j]
        shift[d] += y[r]
    shift /= n
    prod = np.zeros((n_nodes, d + 1, d + 1))
    sums = np.zeros((n_nodes, d + 1))
    x_min = np.empty((n_nodes, d))
    x_max = np.empty((n_nodes, d))
    z = np.empty(d + 1)
    used = np.zeros((n_nodes, d), dtype=np.bool_)
    all_mask = np.ones(d, dtype=np.bool_)
    trial = np.zeros(d + 1)
    work = np.empty((d, d))
    for node in range(n_nodes - 1, -1, -1):
        if is_leaf[node]:
            x_min[node] = X[idx[lo[node]]]
            x_max[node] = X[idx[lo[node]]]
            for i in range(lo[node], hi[node]):
                r = idx[i]
                for j in range(d):
                    z[j] = X[r, j] - shift[j]
                    x_min[node, j] = min(x_min[node, j], X[r, j])
                    x_max[node, j] = max(x_max[node, j], X[r, j])
                z[d] = y[r] - shift[d]
                for a in range(d + 1):
                    sums[node, a] += z[a]
                    for b in range(a + 1):
                        prod[node, a, b] += z[a] * z[b]
            for j in range(d):
                used[node, j] = coef[node, j] != 0.0
            continue
        lc = left[node]
        rc = right[node]
        for a in range(d + 1):
            sums[node, a] = sums[lc, a] + sums[rc, a]
            for b in range(a + 1):
                prod[node, a, b] = prod[lc, a, b] + prod[rc, a, b]
        for j in range(d):
            x_min[node, j] = min(x_min[lc, j], x_min[rc, j])
            x_max[node, j] = max(x_max[lc, j], x_max[rc, j])
        for j in range(d):
            used[node, j] = used[left[node], j] or used[right[node], j]
        used[node, feature[node]] = True
        count = hi[node] - lo[node]
        if count < 3:
            continue
        rows = idx[lo[node] : hi[node]]
        tree_err = 0.0
        for i in range(lo[node], hi[node]):
            tree_err += abs(pred[i] - y[idx[i]])
        n_tree_feats = 0
        for j in range(d):
            if used[node, j]:
                n_tree_feats += 1
        tree_est = tree_err / count * _error_factor(count, n_tree_feats)
        mask = all_mask if all_features else used[node]
        lm_err, n_lm = _fit_from_sums(
            X, y, rows, mask, x_min[node], x_max[node], prod[node], sums[node], shift, work, trial
        )
        lm_est = lm_err / count * _error_factor(count, n_lm)
        if lm_est < tree_est + 0.1 * min_sdr:
            is_leaf[node] = True
            coef[node] = trial
            for i in range(lo[node], hi[node]):
                value = trial[d]
                for j in range(d):
                    value += trial[j] * X[idx[i], j]
                pred[i] = value
            for j in range(d):
                used[node, j] = trial[j] != 0.0
    return compact(is_leaf, feature, threshold, left, right, lo, hi, coef, n_nodes)
