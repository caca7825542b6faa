"""Exploration wrapper: reward bonuses added on top of any model's predictions.

The variance and novelty bonuses are those of Hester and Stone, "Real Time Targeted
Exploration in Large Domains" (ICDL 2010) and "Intrinsically Motivated Model Learning for a
Developing Curious Agent" (ICDL 2012).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from rl_agent.models.model import Change, Model, Prediction
from rl_common import Experience
from rl_common.experience import as_state

#: The exploration modes, as named by the ``--explore`` option.
MODES = (
    "unknown",
    "greedy",
    "epsilongreedy",
    "unvisitedstates",
    "unvisitedactions",
    "variancenovelty",
)
_USES_N = ("unvisitedstates", "unvisitedactions", "variancenovelty")
_USES_V = ("variancenovelty",)

StateKey = tuple[float, ...]


class _Points:
    """A growable ``(size, n)`` array of points (doubling when full)."""

    def __init__(self, n: int, capacity: int = 64) -> None:
        self._rows = np.empty((capacity, n), dtype=np.float64)
        self.size = 0

    @property
    def rows(self) -> np.ndarray:
        return self._rows[: self.size]

    def append(self, point: np.ndarray) -> None:
        if self.size == len(self._rows):
            grown = np.empty((2 * len(self._rows), self._rows.shape[1]), dtype=np.float64)
            grown[: self.size] = self.rows
            self._rows = grown
        self._rows[self.size] = point
        self.size += 1

    def copy(self) -> _Points:
        out = _Points(self._rows.shape[1], max(1, self.size))
        out._rows[: self.size] = self.rows
        out.size = self.size
        return out


class ExplorationModel(Model):
    """Wraps a model and changes its predictions' rewards to drive exploration.

    Modes:
        ``unknown``: a pair the wrapped model does not know gets reward ``qmax`` and
        termination probability 1 (R-MAX optimism).
        ``greedy``, ``epsilongreedy``: predictions pass through unchanged (random actions of
        epsilon-greedy are the agent's business).
        ``unvisitedstates``: reward + ``n`` in a state never seen in an experience.
        ``unvisitedactions``: reward + ``n`` for a (state, action) never seen.
        ``variancenovelty``: reward + ``n`` x novelty + ``v`` x (1 - confidence), where novelty
        is the smallest L1 distance, over visited states with the same action, of the
        features normalised by their ranges, divided by the number of features and capped at
        1 (0 for a visited pair, 1 when the action was never taken). Constant features (zero
        range) add nothing to the distance.

    Each bonus is added once per query to a fresh prediction (the wrapped model's prediction
    is never modified), and the confidence returned is the wrapped model's.

    Args:
        model: the model to wrap; it receives every update.
        mode: one of :data:`MODES`.
        min_state: minimum of each state feature (the environment description's).
        max_state: maximum of each state feature.
        qmax: the largest possible value, ``max_reward / (1 - gamma)``; required by
            ``unknown``.
        n: novelty / unvisited bonus (>= 0), only for the modes that use it.
        v: variance bonus (>= 0), only for ``variancenovelty``.

    Raises:
        ValueError: for an unknown mode (the message lists the valid ones), invalid state
            ranges, a missing or non-finite ``qmax`` in ``unknown`` mode, a negative or
            non-finite ``n`` or ``v``, or a nonzero ``n``/``v`` in a mode that ignores it.
    """

    def __init__(
        self,
        model: Model,
        mode: str,
        *,
        min_state: np.ndarray,
        max_state: np.ndarray,
        qmax: float | None = None,
        n: float = 0.0,
        v: float = 0.0,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown exploration mode {mode!r}; valid modes: {', '.join(MODES)}")
        lo = as_state(min_state, "min_state")
        hi = as_state(max_state, "max_state")
        if lo.shape != hi.shape or lo.size == 0:
            raise ValueError(
                f"min_state and max_state must be equally long and non-empty, got "
                f"{lo.size} and {hi.size} features"
            )
        if np.any(lo > hi):
            raise ValueError(f"min_state exceeds max_state: {lo.tolist()} > {hi.tolist()}")
        if mode == "unknown" and (qmax is None or not math.isfinite(qmax)):
            raise ValueError(f"mode 'unknown' needs a finite qmax, got {qmax!r}")
        for name, value, modes in (("n", n, _USES_N), ("v", v, _USES_V)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
            if value != 0 and mode not in modes:
                raise ValueError(
                    f"{name}={value} has no effect in mode {mode!r}; it is used by "
                    f"{', '.join(modes)}"
                )
        self.model = model
        self.mode = mode
        self.min_state = lo
        self.max_state = hi
        self.qmax = None if qmax is None else float(qmax)
        self.n = float(n)
        self.v = float(v)
        span = hi - lo
        #: Multiplier normalising each feature to [0, 1]; 0 for a constant feature.
        self._scale = np.divide(1.0, span, out=np.zeros_like(span), where=span > 0)
        self._visited_states: set[StateKey] = set()
        self._visited_pairs: set[tuple[StateKey, int]] = set()
        self._points: dict[int, _Points] = {}

    @property
    def n_features(self) -> int:
        """Number of state features."""
        return int(self.min_state.size)

    def update(
        self,
        experiences: Sequence[Experience],
        histories: Sequence[Sequence[int]] | None = None,
    ) -> Change:
        """Train the wrapped model and record the visited states and actions.

        ``histories`` (the k past actions before each experience) go to the wrapped model,
        which must take them (a factored model with a history); the bonuses look at the
        states and actions only.

        Returns:
            The wrapped model's change, plus ``Change.OUTCOMES`` when a reward bonus
            changed: a newly visited state or pair (modes with an ``n`` bonus), or the
            wrapped model's confidence (``variancenovelty`` with a ``v`` bonus).

        Raises:
            ValueError: if a state has the wrong length (nothing is trained or recorded) or
                the wrapped model rejects the experiences.
        """
        keys = [self._key(e.state) for e in experiences]
        if histories is None:
            changed = Change(self.model.update(experiences))
        else:
            changed = Change(self.model.update(experiences, histories))
        new_visit = False
        for key, e in zip(keys, experiences, strict=True):
            new_visit = self._visit(key, e.action) or new_visit
        if new_visit and self.n != 0:
            changed |= Change.OUTCOMES
        if changed & Change.CONFIDENCE and self.v != 0:  # the variance bonus moved
            changed |= Change.OUTCOMES
        return changed

    def query(self, state: np.ndarray, action: int, history: Sequence[int] = ()) -> Prediction:
        """Return the wrapped model's prediction with this mode's reward bonus.

        ``history`` (the last k actions, oldest first) goes to the wrapped model.

        Raises:
            ValueError: if the state has the wrong length or is not finite, the action is
                out of range, or the wrapped model rejects the history.
        """
        key = self._key(state)
        if history:
            pred = self.model.query(np.array(key), action, history)
        else:
            pred = self.model.query(np.array(key), action)
        mode = self.mode
        if mode == "unknown":
            if not pred.known:
                return replace(pred, reward=self.qmax, terminal=1.0)
        elif mode == "unvisitedstates":
            if key not in self._visited_states:
                return replace(pred, reward=pred.reward + self.n)
        elif mode == "unvisitedactions":
            if (key, int(action)) not in self._visited_pairs:
                return replace(pred, reward=pred.reward + self.n)
        elif mode == "variancenovelty":
            bonus = self.n * self.novelty(key, action) + self.v * (1.0 - pred.confidence)
            return replace(pred, reward=pred.reward + bonus)
        return pred

    def novelty(self, state: np.ndarray | StateKey, action: int) -> float:
        """Return the normalised distance, in [0, 1], from ``state`` to the visited states.

        Only states visited with ``action`` count (recorded in ``variancenovelty`` mode).
        """
        key = self._key(state)
        if (key, int(action)) in self._visited_pairs:
            return 0.0
        points = self._points.get(int(action))
        if points is None:
            return 1.0
        dist = np.abs(points.rows - self._normalise(key)).sum(axis=1).min()
        return min(1.0, float(dist) / self.n_features)

    def copy(self) -> ExplorationModel:
        """Return an independent copy, wrapping a copy of the wrapped model."""
        out = ExplorationModel(
            self.model.copy(),
            self.mode,
            min_state=self.min_state,
            max_state=self.max_state,
            qmax=self.qmax,
            n=self.n,
            v=self.v,
        )
        out._visited_states = set(self._visited_states)
        out._visited_pairs = set(self._visited_pairs)
        out._points = {action: points.copy() for action, points in self._points.items()}
        return out

    def _key(self, state: np.ndarray | StateKey) -> StateKey:
        values = as_state(state)
        if values.size != self.n_features:
            raise ValueError(f"state must have {self.n_features} features, got {values.size}")
        return tuple(values.tolist())

    def _normalise(self, key: StateKey) -> np.ndarray:
        return (np.array(key) - self.min_state) * self._scale

    def _visit(self, key: StateKey, action: int) -> bool:
        """Record a visit for the current mode; return True if it was new."""
        if self.mode == "unvisitedstates":
            if key in self._visited_states:
                return False
            self._visited_states.add(key)
            return True
        if self.mode in ("unvisitedactions", "variancenovelty"):
            pair = (key, int(action))
            if pair in self._visited_pairs:
                return False
            self._visited_pairs.add(pair)
            if self.mode == "variancenovelty":
                self._points.setdefault(pair[1], _Points(self.n_features)).append(
                    self._normalise(key)
                )
            return True
        return False
