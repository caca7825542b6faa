"""Decision stumps: one gain-ratio split, rebuilt over all examples after every update.

As the release's ``Stump``: each input is skipped with probability ``feat_pct`` at every
build; the candidate tests are ``x <= m`` for the midpoints ``m`` between consecutive
distinct values and ``x == v`` for every distinct value; candidates whose gain ratios are
within ``tie_margin`` (0.02) of the best so far tie and are chosen among at random. Each side
predicts the empirical frequencies of its outputs.
"""

from __future__ import annotations

import numba
import numpy as np

from rl_agent.models.c45 import (
    DiscreteTreeLearner,
    entropy,
    gain_ratio,
    is_better,
    seed_state,
    uniform,
)
from rl_agent.models.flat_tree import FlatTree
from rl_common.seeding import SeedLike


class Stump(DiscreteTreeLearner):
    """A one-split tree over discrete outputs.

    Args:
        n_inputs: length of every input vector.
        feat_pct: probability of skipping each input at every build.
        seed: random stream (input skipping, tie breaks).
        tie_margin: gain ratios closer than this to the best tie (the release: 0.02).
    """

    def __init__(
        self,
        n_inputs: int,
        *,
        feat_pct: float = 0.0,
        seed: SeedLike = None,
        tie_margin: float = 0.02,
    ) -> None:
        super().__init__(n_inputs, feat_pct=feat_pct, seed=seed)
        if tie_margin < 0:
            raise ValueError(f"tie_margin must be >= 0, got {tie_margin}")
        self.tie_margin = float(tie_margin)

    def _learn(self, first: int) -> bool:
        if self.n_examples == first:
            return False
        classes, cls = np.unique(self.data.y, return_inverse=True)
        dim, value, is_equal, leaf_n, start, value_ids, counts = build_stump(
            self.data.X, cls.astype(np.int64), classes.size, self.feat_pct, self.tie_margin,
            seed_state(self.rng),
        )
        if dim < 0:
            self.tree = FlatTree(
                leaf_n=leaf_n, start=start, values=classes[value_ids], counts=counts
            )
        else:
            self.tree = FlatTree(
                feature=np.array([dim, -1, -1]),
                threshold=np.array([value, 0.0, 0.0]),
                equal=np.array([is_equal, 0, 0], dtype=np.int8),
                left=np.array([1, -1, -1]),
                right=np.array([2, -1, -1]),
                leaf=np.array([-1, 0, 1]),
                leaf_n=leaf_n,
                start=start,
                values=classes[value_ids],
                counts=counts,
            )
        self.rebuilds += 1
        return True


@numba.njit(nogil=True, cache=True)
def build_stump(X, cls, n_classes, feat_pct, margin, state):  # noqa: N803, pragma: no cover
    """Choose the best split of all examples; return it and the leaf arrays.

    Return ``(input, value, is_equal, leaf_n, start, class ids, counts)``. The input is -1
    (and there is one leaf) when no input has two distinct values or all were skipped.
    """
    n, n_inputs = X.shape
    total = np.zeros(n_classes, dtype=np.int64)
    for i in range(n):
        total[cls[i]] += 1
    info_all = entropy(total, n)
    best, best_dim, best_val, best_eq = -1.0, -1, 0.0, 0
    n_ties = 0
    below = np.zeros(n_classes, dtype=np.int64)
    group = np.zeros(n_classes, dtype=np.int64)
    for dim in range(n_inputs):
        if feat_pct > 0.0 and uniform(state) < feat_pct:
            continue
        vals = X[:, dim].copy()
        order = np.argsort(vals)
        if vals[order[0]] == vals[order[n - 1]]:
            continue  # a constant input separates nothing
        below[:] = 0
        n_below = 0
        i = 0
        while i < n:
            v = vals[order[i]]
            if i > 0:
                cut = 0.5 * (vals[order[i - 1]] + v)
                ratio = gain_ratio(below, n_below, total, n, info_all)
                take, n_ties = is_better(ratio, best, n_ties, margin, state)
                if take:
                    best, best_dim, best_val, best_eq = ratio, dim, cut, 0
            group[:] = 0
            j = i
            while j < n and vals[order[j]] == v:
                group[cls[order[j]]] += 1
                j += 1
            ratio = gain_ratio(group, j - i, total, n, info_all)
            take, n_ties = is_better(ratio, best, n_ties, margin, state)
            if take:
                best, best_dim, best_val, best_eq = ratio, dim, v, 1
            below += group
            n_below += j - i
            i = j
    n_leaves = 1 if best_dim < 0 else 2
    side_counts = np.zeros((n_leaves, n_classes), dtype=np.int64)
    for i in range(n):
        side = 0
        if best_dim >= 0:
            x = X[i, best_dim]
            side = 0 if (x == best_val if best_eq else x <= best_val) else 1
        side_counts[side, cls[i]] += 1
    leaf_n = side_counts.sum(axis=1)
    start = np.zeros(n_leaves + 1, dtype=np.int64)
    n_values = np.count_nonzero(side_counts)
    value_ids = np.zeros(n_values, dtype=np.int64)
    counts = np.zeros(n_values)
    k = 0
    for side in range(n_leaves):
        for c in range(n_classes):
            if side_counts[side, c] > 0:
                value_ids[k] = c
                counts[k] = side_counts[side, c]
                k += 1
        start[side + 1] = k
    return best_dim, best_val, best_eq, leaf_n, start, value_ids, counts
