"""Growable stores of training examples (no preallocated 200,000-slot buffers).

A model's trees share one :class:`InputStore`: each input row is stored once, and each
tree's :class:`ExampleBuffer` holds the row numbers of its examples and its own targets
(trees see different examples and, with noise, different targets). A tree without a
store keeps its own rows.
"""

from __future__ import annotations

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

    @property
    def nbytes(self) -> int:
        """Bytes held by the rows' array (its spare capacity included)."""
        return self._x.nbytes


class ExampleBuffer:
    """Rows of inputs ``X`` and one target each, in arrays that double when full.

    Args:
        n_inputs: length of every input row.
        capacity: initial number of rows.
        store: the model's shared rows: the buffer then keeps row numbers into it, not
            rows, and :meth:`extend` takes the row numbers.
    """

    def __init__(self, n_inputs: int, capacity: int = 64, store: InputStore | None = None) -> None:
        self.n_inputs = n_inputs
        self.store = store
        self._x = np.empty((0 if store else capacity, n_inputs), dtype=np.float64)
        self._ids = np.empty(capacity if store else 0, dtype=np.int64)
        self._y = np.empty(capacity, dtype=np.float64)
        self.size = 0

    @property
    def X(self) -> np.ndarray:  # noqa: N802 (the usual name of a design matrix)
        """The inputs so far, ``(size, n_inputs)``.

        A view (do not keep it across appends), or with a store a new array.
        """
        return self.rows_from(0)

    def rows_from(self, first: int) -> np.ndarray:
        """Return the inputs of examples ``first ..`` (as :attr:`X`, without the others)."""
        if self.store is not None:
            return self.store.rows(self._ids[first : self.size])
        return self._x[first : self.size]

    @property
    def y(self) -> np.ndarray:
        """The targets so far, ``(size,)`` (a view)."""
        return self._y[: self.size]

    def extend(self, X: np.ndarray, y: np.ndarray, ids: np.ndarray | None = None) -> None:  # noqa: N803
        """Add several examples; with a store, ``ids`` are the rows of ``X`` in it.

        Raises:
            ValueError: if the buffer has a store and ``ids`` is missing or of another
                length than ``y``.
        """
        need = self.size + len(y)
        if need > self._y.size:
            capacity = max(need, 2 * self._y.size)
            self._y = _grown(self._y, self.size, capacity)
            if self.store is not None:
                self._ids = _grown(self._ids, self.size, capacity)
            else:
                self._x = _grown(self._x, self.size, capacity)
        if self.store is not None:
            if ids is None or len(ids) != len(y):
                raise ValueError("a buffer with a store takes the row numbers of its examples")
            self._ids[self.size : need] = ids
        else:
            self._x[self.size : need] = X
        self._y[self.size : need] = y
        self.size = need

    def copy(self) -> ExampleBuffer:
        """Return an independent copy (sharing the store, whose rows never change)."""
        out = ExampleBuffer(self.n_inputs, max(1, self.size), self.store)
        ids = self._ids[: self.size] if self.store is not None else None
        out.extend(self.rows_from(0) if self.store is None else None, self.y, ids)
        return out

    @property
    def nbytes(self) -> int:
        """Bytes held by this buffer's own arrays (a shared store not counted)."""
        return self._x.nbytes + self._ids.nbytes + self._y.nbytes
