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
    """Maps continuous states to a grid of equal steps per feature, anchored at the minimum.

    A feature with ``bins`` steps of width ``w = (max - min) / bins`` has the grid points
    ``min, min + w, ..., max``; a state is represented by the nearest grid point of each
    feature (:meth:`snap`). Values already on the grid, such as the car's integer target
    velocities or its pedal levels, are kept exactly. (The original rounded to multiples of
    the width anchored at 0, so features whose minimum is not a multiple of the width were
    shifted; a bin centre would shift every on-grid value by half a step.)

    Args:
        min_state: minimum of each feature.
        max_state: maximum of each feature.
        bins: steps per feature (one int for all, or one per feature); 0 leaves a feature
            as it is (already discrete).

    Raises:
        ValueError: for negative step counts or a length mismatch.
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
        """Return each gridded feature's nearest grid index, 0..bins (others unchanged)."""
        state = np.asarray(state, dtype=np.float64)
        out = state.copy()
        on = (self.bins > 0) & (self.width > 0)
        idx = np.floor((state[on] - self.min_state[on]) / self.width[on] + 0.5)
        out[on] = np.clip(idx, 0, self.bins[on])
        return out

    def snap(self, state: np.ndarray) -> np.ndarray:
        """Return the grid point that represents ``state``."""
        state = np.asarray(state, dtype=np.float64)
        out = state.copy()
        on = (self.bins > 0) & (self.width > 0)
        out[on] = self.min_state[on] + self.index(state)[on] * self.width[on]
        return out


def make_discretizer(
    min_state: np.ndarray, max_state: np.ndarray, nstates: int = 0, bins: str = ""
) -> Discretizer | None:
    """Return the grid that the ``nstates`` / ``bins`` options ask for, or None for none.

    Args:
        min_state: minimum of each feature.
        max_state: maximum of each feature.
        nstates: steps for every feature (0: no grid).
        bins: steps per feature, comma-separated (``"12,120,4,10"``); overrides ``nstates``.

    Raises:
        ValueError: if ``bins`` is not a list of integers, one per feature, or a count is
            negative.
    """
    if bins:
        try:
            per_feature = [int(b) for b in bins.split(",")]
        except ValueError:
            raise ValueError(f"bins must be comma-separated integers, got {bins!r}") from None
        if len(per_feature) != len(min_state):
            raise ValueError(f"bins needs one count per feature ({len(min_state)}), got {bins!r}")
        return Discretizer(min_state, max_state, per_feature)
    if nstates < 0:
        raise ValueError(f"nstates must be >= 0, got {nstates}")
    if nstates:
        return Discretizer(min_state, max_state, nstates)
    return None
