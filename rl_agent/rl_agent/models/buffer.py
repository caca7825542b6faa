"""Growable stores of training examples (no preallocated 200,000-slot buffers).

Input rows live in an :class:`InputStore`, each stored once: a model's trees share one,
a tree trained on its own has a private one. Each tree's :class:`ExampleBuffer` holds the
row numbers of its examples and its own targets (trees see different examples and, with
noise, different targets). The store also keeps its rows sorted by each input, for the
learners whose builds need presorted examples (M5): once for all its trees, not per tree.
"""

from __future__ import annotations

import numba
import numpy as np


def _grown(array: np.ndarray, size: int, capacity: int) -> np.ndarray:
    """Return ``array``'s first ``size`` entries in a new array of ``capacity`` rows."""
    out = np.empty((capacity, *array.shape[1:]), dtype=array.dtype)
    out[:size] = array[:size]
    return out


class InputStore:
    """Input rows appended once, read by row number; rows never change once stored.

    Args:
        n_inputs: length of every row.
        capacity: initial number of rows (doubles when full).
    """

    def __init__(self, n_inputs: int, capacity: int = 64) -> None:
        self.n_inputs = n_inputs
        self._x = np.empty((capacity, n_inputs), dtype=np.float64)
        self.size = 0
        #: Row j lists the rows ``0 .. _sorted - 1`` sorted (stably) by input j; kept
        #: only once :meth:`order_of` is first called (M5 stores), extended lazily.
        self._order = np.empty((n_inputs, 0), dtype=np.int32)
        self._sorted = 0

    def append(self, X: np.ndarray) -> np.ndarray:  # noqa: N803
        """Store the rows of ``X``; return their row numbers."""
        need = self.size + len(X)
        if need > len(self._x):
            self._x = _grown(self._x, self.size, max(need, 2 * len(self._x)))
        self._x[self.size : need] = X
        ids = np.arange(self.size, need, dtype=np.int64)
        self.size = need
        return ids

    def rows(self, ids: np.ndarray) -> np.ndarray:
        """Return the rows ``ids`` (a new array)."""
        return self._x[ids]

    def order_of(self, ids: np.ndarray) -> np.ndarray:
        """Return the examples ``ids`` (increasing row numbers) sorted by each input.

        Returns:
            A new ``(n_inputs, len(ids))`` int64 array whose row j lists positions in
            ``ids`` sorted by input j, ties in the order of ``ids``: the stable argsort of
            ``rows(ids)``, as ``np.argsort(rows(ids), axis=0, kind="stable").T``.
        """
        if self._order.shape[1] < self.size:
            width = max(self.size, 2 * self._order.shape[1], 16)
            grown = np.empty((self.n_inputs, width), dtype=np.int32)
            grown[:, : self._sorted] = self._order[:, : self._sorted]
            self._order = grown
        _insert_sorted(self._x, self._order, self._sorted, self.size)
        self._sorted = self.size
        return _members_order(self._order[:, : self.size], ids)

    @property
    def nbytes(self) -> int:
        """Bytes held by the rows' and the sort orders' arrays (spare capacity included)."""
        return self._x.nbytes + self._order.nbytes


class ExampleBuffer:
    """Row numbers into an input store and one target each, in arrays that double when full.

    Args:
        n_inputs: length of every input row.
        capacity: initial number of examples.
        store: the model's shared rows: :meth:`extend` then takes the examples' row
            numbers in it. Without one the buffer stores its rows in a private store.
    """

    def __init__(self, n_inputs: int, capacity: int = 64, store: InputStore | None = None) -> None:
        self.n_inputs = n_inputs
        self._private = store is None
        self.store = InputStore(n_inputs, capacity) if store is None else store
        self._ids = np.empty(capacity, dtype=np.int64)
        self._y = np.empty(capacity, dtype=np.float64)
        self.size = 0

    @property
    def X(self) -> np.ndarray:  # noqa: N802 (the usual name of a design matrix)
        """The inputs so far, ``(size, n_inputs)`` (a new array)."""
        return self.rows_from(0)

    def rows_from(self, first: int) -> np.ndarray:
        """Return the inputs of examples ``first ..`` (as :attr:`X`, without the others)."""
        return self.store.rows(self._ids[first : self.size])

    def order(self) -> np.ndarray:
        """Return the examples sorted by each input (:meth:`InputStore.order_of`)."""
        return self.store.order_of(self._ids[: self.size])

    @property
    def y(self) -> np.ndarray:
        """The targets so far, ``(size,)`` (a view)."""
        return self._y[: self.size]

    def extend(self, X: np.ndarray, y: np.ndarray, ids: np.ndarray | None = None) -> None:  # noqa: N803
        """Add several examples; with a shared store, ``ids`` are the rows of ``X`` in it.

        Raises:
            ValueError: if the store is shared and ``ids`` is missing or of another length
                than ``y``.
        """
        if self._private:
            ids = self.store.append(X)
        elif ids is None or len(ids) != len(y):
            raise ValueError("a buffer with a store takes the row numbers of its examples")
        need = self.size + len(y)
        if need > self._y.size:
            capacity = max(need, 2 * self._y.size)
            self._y = _grown(self._y, self.size, capacity)
            self._ids = _grown(self._ids, self.size, capacity)
        self._ids[self.size : need] = ids
        self._y[self.size : need] = y
        self.size = need

    @property
    def nbytes(self) -> int:
        """Bytes held by this buffer's arrays, its store's if private (not a shared one)."""
        own = self._ids.nbytes + self._y.nbytes
        return own + self.store.nbytes if self._private else own


@numba.njit(nogil=True, cache=True)
def _insert_sorted(X, order, first, n):  # noqa: N803  # pragma: no cover (compiled)
    """Insert rows ``first .. n - 1`` into ``order[j, :first]``, each row sorted by input j.

    Each new row goes after the equal values, so the order matches a stable argsort.
    """
    for r in range(first, n):
        for j in range(order.shape[0]):
            v = X[r, j]
            a = 0
            b = r
            while a < b:
                m = (a + b) // 2
                if X[order[j, m], j] <= v:
                    a = m + 1
                else:
                    b = m
            for i in range(r, a, -1):
                order[j, i] = order[j, i - 1]
            order[j, a] = r


@numba.njit(nogil=True, cache=True)
def _members_order(order, ids):  # pragma: no cover (compiled)
    """Return ``order`` (rows sorted by each input) restricted to ``ids``, as positions in it."""
    n_rows = order.shape[1]
    position = np.full(n_rows, -1, dtype=np.int64)
    for i in range(ids.size):
        position[ids[i]] = i
    out = np.empty((order.shape[0], ids.size), dtype=np.int64)
    for j in range(order.shape[0]):
        k = 0
        for r in range(n_rows):
            p = position[order[j, r]]
            if p >= 0:
                out[j, k] = p
                k += 1
    return out
