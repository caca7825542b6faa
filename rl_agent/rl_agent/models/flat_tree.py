"""Trees in flat arrays, and the compiled walk from the root to a leaf.

A tree of ``n`` nodes is a set of parallel arrays. Node ``i`` is a leaf when
``feature[i] == -1``; then ``leaf[i]`` indexes the leaf payload. Otherwise it tests input
``feature[i]`` against ``threshold[i]``: ``x <= threshold`` when ``equal[i]`` is 0, or
``x == threshold`` when it is 1, and goes to ``left[i]`` if the test holds, else
``right[i]``. The root is node 0.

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
