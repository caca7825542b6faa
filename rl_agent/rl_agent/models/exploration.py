"""Exploration wrapper: reward bonuses added on top of any model's predictions.

The variance and novelty bonuses are those of Hester and Stone, "Real Time Targeted
Exploration in Large Domains" (ICDL 2010) and "Intrinsically Motivated Model Learning for a
Developing Curious Agent" (ICDL 2012).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import NamedTuple

import numba
import numpy as np

from rl_agent.models.factored import FactoredModel
from rl_agent.models.model import Change, Model, Prediction
from rl_agent.models.packed import PackedModel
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
#: A :class:`Bonus`'s ``mode``: no bonus (a plain model, or the greedy modes), then one
#: code per bonus mode.
NO_BONUS, UNKNOWN, UNVISITED_STATES, UNVISITED_ACTIONS, VARIANCE_NOVELTY = range(5)
_CODES = {"unknown": UNKNOWN, "unvisitedstates": UNVISITED_STATES,
          "unvisitedactions": UNVISITED_ACTIONS, "variancenovelty": VARIANCE_NOVELTY}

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


def _frozen(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


class Bonus(NamedTuple):
    """An exploration wrapper's bonuses as read-only arrays, for compiled code.

    :func:`bonus_reward` reads it, for the wrapper's own queries and inside the planner's
    compiled search alike.

    Attributes:
        mode: :data:`NO_BONUS`, :data:`UNKNOWN`, :data:`UNVISITED_STATES`,
            :data:`UNVISITED_ACTIONS` or :data:`VARIANCE_NOVELTY`.
        qmax: the optimistic value of ``unknown`` (0 in the other modes).
        n: the novelty / unvisited bonus.
        v: the variance bonus.
        lo: the features' minima.
        scale: the multipliers normalising each feature to [0, 1] (0 for a constant one).
        visited: the visited keys, one per row, in lexicographic order: a state then the
            action (``unvisitedactions``) or 0 (``unvisitedstates``); no rows otherwise.
        points: the normalised states visited with each action (``variancenovelty``),
            action ``a``'s in rows ``starts[a]`` to ``starts[a + 1]``.
        starts: ``points``' offsets per action, for the actions up to the largest taken.
    """

    mode: int
    qmax: float
    n: float
    v: float
    lo: np.ndarray
    scale: np.ndarray
    visited: np.ndarray
    points: np.ndarray
    starts: np.ndarray


def _bonus(mode: int, lo: np.ndarray, scale: np.ndarray, qmax: float = 0.0, n: float = 0.0,
           v: float = 0.0, visited: np.ndarray | None = None, points: np.ndarray | None = None,
           starts: np.ndarray | None = None) -> Bonus:
    """Return a :class:`Bonus` of read-only copies (one array type for compiled code)."""
    width = lo.size
    visited = np.zeros((0, width + 1)) if visited is None else visited
    points = np.zeros((0, width)) if points is None else points
    starts = np.zeros(1, dtype=np.int64) if starts is None else starts
    return Bonus(int(mode), float(qmax), float(n), float(v),
                 *(_frozen(np.array(a, dtype=dtype, order="C")) for a, dtype in (
                     (lo, np.float64), (scale, np.float64), (visited, np.float64),
                     (points, np.float64), (starts, np.int64))))


#: The bonus of a model without one (a plain :class:`FactoredModel`).
NO_EXPLORATION = _bonus(NO_BONUS, np.zeros(1), np.zeros(1))


@numba.njit(nogil=True, cache=True)
def _is_visited(visited, state, last):  # pragma: no cover (compiled)
    """Return True if the row ``(state..., last)`` is in the sorted ``visited`` rows."""
    n = state.size
    lo, hi = 0, visited.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        order = 0
        for f in range(n + 1):
            value = state[f] if f < n else last
            if visited[mid, f] != value:
                order = -1 if visited[mid, f] < value else 1
                break
        if order == 0:
            return True
        if order < 0:
            lo = mid + 1
        else:
            hi = mid
    return False


@numba.njit(nogil=True, cache=True)
def novelty_of(B, state, action):  # noqa: N803  # pragma: no cover (compiled)
    """Return the novelty of ``(state, action)`` under ``B`` (see :class:`ExplorationModel`)."""
    if action < 0 or action + 1 >= B.starts.size or B.starts[action] == B.starts[action + 1]:
        return 1.0
    n = state.size
    best = np.inf
    for i in range(B.starts[action], B.starts[action + 1]):
        dist = 0.0
        for f in range(n):
            dist += abs(B.points[i, f] - (state[f] - B.lo[f]) * B.scale[f])
        best = min(best, dist)
    return min(1.0, best / n)


@numba.njit(nogil=True, cache=True)
def bonus_reward(  # pragma: no cover (compiled)
    B, state, action, reward, terminal, confidence, known  # noqa: N803
):
    """Return ``(reward, terminal)`` of a prediction for ``(state, action)`` with ``B``'s bonus.

    ``known`` is read in the ``unknown`` mode only (callers may skip computing it in the
    others); ``confidence`` in ``variancenovelty`` only.
    """
    mode = B.mode
    if mode == UNKNOWN:
        if not known:
            return B.qmax, 1.0
    elif mode == UNVISITED_STATES:
        if not _is_visited(B.visited, state, 0.0):
            reward += B.n
    elif mode == UNVISITED_ACTIONS:
        if not _is_visited(B.visited, state, float(action)):
            reward += B.n
    elif mode == VARIANCE_NOVELTY:
        if B.n != 0.0:  # the scan over the visits only when it pays
            reward += B.n * novelty_of(B, state, action)
        reward += B.v * (1.0 - confidence)
    return reward, terminal


def with_bonus(bonus: Bonus, state: np.ndarray, action: int, pred: Prediction) -> Prediction:
    """Return ``pred`` (a prediction for ``(state, action)``) with ``bonus`` added.

    A fresh prediction: ``pred`` itself is returned unchanged when there is no bonus.
    """
    if bonus.mode == NO_BONUS:
        return pred
    reward, terminal = bonus_reward(bonus, np.asarray(state, dtype=np.float64), int(action),
                                    float(pred.reward), float(pred.terminal),
                                    float(pred.confidence), bool(pred.known))
    return replace(pred, reward=reward, terminal=terminal)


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
        self._bonus: Bonus | None = None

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
        if new_visit:
            self._bonus = None  # rebuilt at the next use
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
        x = np.array(self._key(state))
        if history:
            pred = self.model.query(x, action, history)
        else:
            pred = self.model.query(x, action)
        return with_bonus(self.bonus, x, action, pred)

    def novelty(self, state: np.ndarray | StateKey, action: int) -> float:
        """Return the normalised distance, in [0, 1], from ``state`` to the visited states.

        Only states visited with ``action`` count; they are recorded in ``variancenovelty``
        mode only (every pair has novelty 1 in the other modes).
        """
        return float(novelty_of(self.bonus, np.array(self._key(state)), int(action)))

    @property
    def bonus(self) -> Bonus:
        """The bonuses as arrays (:class:`Bonus`), as of the last update; read-only.

        Rebuilt after an update that visited a new state or pair (in O(visits log
        visits)), so that a published one never changes.
        """
        if self._bonus is None:
            self._bonus = self._build_bonus()
        return self._bonus

    def _build_bonus(self) -> Bonus:
        mode = _CODES.get(self.mode, NO_BONUS)
        visited = points = starts = None
        if mode == UNVISITED_STATES and self._visited_states:
            visited = np.array([(*key, 0.0) for key in self._visited_states])
        elif mode == UNVISITED_ACTIONS and self._visited_pairs:
            visited = np.array([(*key, float(a)) for key, a in self._visited_pairs])
        if visited is not None:
            visited = visited[np.lexsort(visited.T[::-1])]
        if mode == VARIANCE_NOVELTY and self._points:
            top = max(self._points)
            sizes = [self._points[a].size if a in self._points else 0 for a in range(top + 1)]
            starts = np.concatenate([[0], np.cumsum(sizes)])
            points = np.concatenate([self._points[a].rows for a in sorted(self._points)])
        return _bonus(mode, self.min_state, self._scale, self.qmax or 0.0, self.n, self.v,
                      visited, points, starts)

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


def packed_form(model: Model) -> tuple[PackedModel | None, Bonus] | None:
    """Return what compiled code plans on for ``model``: its packed forests and bonus.

    A :class:`FactoredModel` has no bonus (:data:`NO_EXPLORATION`); an
    :class:`ExplorationModel` of one adds its :attr:`~ExplorationModel.bonus`. The packed
    forests are None while the model has no reward example (it answers
    :func:`~rl_agent.models.model.unknown_prediction`, plus the bonus). None for any other
    model: it is asked from Python.
    """
    inner, bonus = model, NO_EXPLORATION
    if isinstance(model, ExplorationModel):
        inner, bonus = model.model, model.bonus
    if not isinstance(inner, FactoredModel):
        return None
    return (inner.packed if inner.reward_forest.n_examples else None), bonus
