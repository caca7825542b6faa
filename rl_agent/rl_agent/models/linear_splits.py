"""Linear-splits trees: splits chosen by how much they reduce the error of linear fits.

As the release's ``LinearSplitsTree``: every node's quality is the mean absolute residual
of a least-squares linear model of its examples; a split ``x <= v`` is scored by how much
the size-weighted mean error of linear models on its two sides is below the node's; every
leaf holds its linear model. There is no pruning. The tree is rebuilt only when a new
example is not predicted exactly.
"""

from __future__ import annotations

import numba
import numpy as np

from rl_agent.models.m5 import (
    MIN_SDR_FRACTION,
    LinearTreeLearner,
    build_seed,
    candidates,
    compact,
    fit_linear,
    flat_linear_tree,
    mispredicted,
    partition,
    with_counts,
)
from rl_common.seeding import SeedLike


class LinearSplitsTree(LinearTreeLearner):
    """A tree with linear leaves whose splits most reduce the linear-fit error.

    Args:
        n_inputs: length of every input vector.
        output_range: range of the output; a split must reduce the mean absolute error by
            ``1e-4 * output_range`` (and a non-root node whose fit is that good is a leaf).
            A zero range is treated as 1.
        input_bounds: see :class:`~rl_agent.models.m5.LinearTreeLearner`.
        feat_pct: probability of skipping each split candidate, redrawn every build.
        seed: random stream for the candidate skipping.

    Raises:
        ValueError: as :class:`~rl_agent.models.m5.LinearTreeLearner`.
    """

    def __init__(
        self,
        n_inputs: int,
        *,
        output_range: float = 1.0,
        input_bounds: tuple[np.ndarray, np.ndarray] | None = None,
        feat_pct: float = 0.0,
        seed: SeedLike = None,
    ) -> None:
        super().__init__(
            n_inputs, output_range=output_range, input_bounds=input_bounds, feat_pct=feat_pct,
            seed=seed,
        )
        self.min_error = MIN_SDR_FRACTION * self.output_range

    def _learn(self, first: int) -> bool:
        new = self.data.rows_from(first)
        if first > 0 and not mispredicted(self.tree, new, self.data.y[first:]):
            self.tree = with_counts(self.tree, new)
            return True
        arrays = build_linear_splits(
            self.data.X,
            self.data.y,
            self.min_error,
            self.feat_pct,
            build_seed(self.rng, self.feat_pct),
        )
        self.tree = flat_linear_tree(*arrays)
        self.rebuilds += 1
        return True


@numba.njit(nogil=True, cache=True)
def _mean_error(X, y, rows, mask, coef):  # noqa: N803  # pragma: no cover
    err, _ = fit_linear(X, y, rows, mask, coef)
    return err / rows.size


@numba.njit(nogil=True, cache=True)
def _best_error_split(X, y, rows, node_error, feat_pct):  # noqa: N803  # pragma: no cover
    """Return ``(reduction, dim, value, left error, right error)`` of the best split."""
    n = rows.size
    d = X.shape[1]
    mask = np.ones(d, dtype=np.bool_)
    trial = np.zeros(d + 1)
    best = (-1.0, -1, 0.0, 0.0, 0.0)
    for dim in range(d):
        values = X[rows, dim]
        order = np.argsort(values)
        sorted_values = values[order]
        if sorted_values[0] == sorted_values[-1]:
            continue
        sorted_rows = rows[order]
        p = 0
        for value in candidates(sorted_values):
            if feat_pct > 0.0 and np.random.random() < feat_pct:
                continue
            while sorted_values[p] <= value:
                p += 1
            err_left = _mean_error(X, y, sorted_rows[:p], mask, trial)
            err_right = _mean_error(X, y, sorted_rows[p:], mask, trial)
            reduction = node_error - (p * err_left + (n - p) * err_right) / n
            if reduction > best[0]:
                best = (reduction, dim, value, err_left, err_right)
    return best


@numba.njit(nogil=True, cache=True)
def build_linear_splits(X, y, min_error, feat_pct, seed):  # noqa: N803  # pragma: no cover
    """Build a linear-splits tree on all examples; return :func:`~.m5.compact`'s arrays."""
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
    error = np.zeros(cap)
    coef = np.zeros((cap, d + 1))
    mask = np.ones(d, dtype=np.bool_)
    idx = np.arange(n)
    buf = np.empty(n, dtype=np.int64)
    hi[0] = n
    error[0] = _mean_error(X, y, idx, mask, coef[0])
    n_nodes = 1
    stack = np.empty(cap, dtype=np.int64)
    stack[0] = 0
    top = 1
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
            coef[node, :d] = 0.0
            coef[node, d] = y[rows[0]]
            continue
        if node > 0 and error[node] < min_error:
            fit_linear(X, y, rows, mask, coef[node])
            continue
        reduction, dim, value, err_left, err_right = _best_error_split(
            X, y, rows, error[node], feat_pct
        )
        if dim < 0 or reduction < min_error:
            fit_linear(X, y, rows, mask, coef[node])
            continue
        mid = partition(X, idx, lo[node], hi[node], dim, value, buf)
        is_leaf[node] = False
        feature[node] = dim
        threshold[node] = value
        left[node] = n_nodes
        right[node] = n_nodes + 1
        lo[n_nodes], hi[n_nodes], error[n_nodes] = lo[node], mid, err_left
        lo[n_nodes + 1], hi[n_nodes + 1], error[n_nodes + 1] = mid, hi[node], err_right
        stack[top] = n_nodes + 1
        stack[top + 1] = n_nodes
        top += 2
        n_nodes += 2
    return compact(is_leaf, feature, threshold, left, right, lo, hi, coef, n_nodes)
