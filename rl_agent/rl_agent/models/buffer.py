"""A growable store of training examples (no preallocated 200,000-slot buffers)."""

from __future__ import annotations

import numpy as np


class ExampleBuffer:
    """Rows of inputs ``X`` and one target each, in arrays that double when full.

    Args:
        n_inputs: length of every input row.
        capacity: initial number of rows.
    """

    def __init__(self, n_inputs: int, capacity: int = 64) -> None:
        self.n_inputs = n_inputs
        self._x = np.empty((capacity, n_inputs), dtype=np.float64)
        self._y = np.empty(capacity, dtype=np.float64)
        self.size = 0

    @property
    def X(self) -> np.ndarray:  # noqa: N802 (the usual name of a design matrix)
        """The inputs so far, ``(size, n_inputs)`` (a view: do not keep it across appends)."""
        return self._x[: self.size]

    @property
    def y(self) -> np.ndarray:
        """The targets so far, ``(size,)`` (a view)."""
        return self._y[: self.size]

    def append(self, x: np.ndarray, y: float) -> None:
        """Add one example."""
        if self.size == self._y.size:
            self._grow(2 * self._y.size)
        self._x[self.size] = x
        self._y[self.size] = y
        self.size += 1

    def extend(self, X: np.ndarray, y: np.ndarray) -> None:  # noqa: N803
        """Add several examples."""
        need = self.size + len(y)
        if need > self._y.size:
            self._grow(max(need, 2 * self._y.size))
        self._x[self.size : need] = X
        self._y[self.size : need] = y
        self.size = need

    def _grow(self, capacity: int) -> None:
        x = np.empty((capacity, self.n_inputs), dtype=np.float64)
        y = np.empty(capacity, dtype=np.float64)
        x[: self.size] = self._x[: self.size]
        y[: self.size] = self._y[: self.size]
        self._x, self._y = x, y

    def copy(self) -> ExampleBuffer:
        """Return an independent copy."""
        out = ExampleBuffer(self.n_inputs, max(1, self.size))
        out.extend(self.X, self.y)
        return out

    @property
    def nbytes(self) -> int:
        """Bytes held by the arrays."""
        return self._x.nbytes + self._y.nbytes
