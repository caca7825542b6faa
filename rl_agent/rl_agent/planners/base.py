"""The interface of every planner, and the discretisation of continuous states."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from rl_agent.models.model import Model
from rl_common import Experience


class Planner(ABC):
    """Computes actions from a learned model.

    The agent calls :meth:`set_model` once, :meth:`observe` with every real experience,
    :meth:`plan_on_new_model` after the model changed, :meth:`set_first` at each episode
    start, and :meth:`best_action` to act.
    """

    @abstractmethod
    def set_model(self, model: Model) -> None:
        """Plan on ``model`` from now on."""

    def observe(self, experience: Experience) -> None:
        """Take note of a real experience (for example, its states join the state set)."""
        return None

    @abstractmethod
    def plan_on_new_model(self) -> None:
        """Update the plan after the model changed (within the planner's budget)."""

    @abstractmethod
    def best_action(self, state: np.ndarray, history: Sequence[int] = ()) -> int:
        """Return the best action for ``state`` (planning from it first, within budget)."""

    def set_first(self) -> None:
        """Mark the start of an episode."""
        return None


class Discretizer:
    """Maps continuous states to bins of equal width per feature, anchored at the minimum.

    Bin ``i`` of a feature covers ``[min + i w, min + (i + 1) w)`` with ``w = (max - min) /
    bins``; the maximum belongs to the last bin. (The original anchored bins at 0, so
    features whose minimum is not a multiple of the width got a shifted, partial first bin.)

    Args:
        min_state: minimum of each feature.
        max_state: maximum of each feature.
        bins: bins per feature (one int for all, or one per feature); 0 leaves a feature
            as it is (already discrete).

    Raises:
        ValueError: for negative bin counts or a length mismatch.
    """

    def __init__(
        self, min_state: np.ndarray, max_state: np.ndarray, bins: int | Sequence[int]
    ) -> None:
        self.min_state = np.asarray(min_state, dtype=np.float64)
        self.max_state = np.asarray(max_state, dtype=np.float64)
        counts = np.broadcast_to(np.asarray(bins, dtype=np.int64), self.min_state.shape)
        if counts.shape != self.min_state.shape:
            raise ValueError(f"need {self.min_state.size} bin counts, got {np.size(bins)}")
        if (counts < 0).any():
            raise ValueError(f"bin counts must be >= 0, got {counts.tolist()}")
        self.bins = counts.copy()
        span = self.max_state - self.min_state
        self.width = np.where(self.bins > 0, span / np.maximum(self.bins, 1), 0.0)

    def index(self, state: np.ndarray) -> np.ndarray:
        """Return the bin of each binned feature (the value itself for unbinned ones)."""
        state = np.asarray(state, dtype=np.float64)
        out = state.copy()
        binned = (self.bins > 0) & (self.width > 0)
        idx = np.floor((state[binned] - self.min_state[binned]) / self.width[binned])
        out[binned] = np.clip(idx, 0, self.bins[binned] - 1)
        return out

    def center(self, state: np.ndarray) -> np.ndarray:
        """Return the representative state of ``state``'s bin (its centre)."""
        state = np.asarray(state, dtype=np.float64)
        out = state.copy()
        binned = (self.bins > 0) & (self.width > 0)
        out[binned] = self.min_state[binned] + (self.index(state)[binned] + 0.5) * self.width[
            binned
        ]
        return out
