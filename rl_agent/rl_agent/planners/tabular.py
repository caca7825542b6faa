"""Shared machinery of the tabular planners: the state table, the model cache, the budgets.

The table holds every state seen so far: the real ones (from :meth:`Planner.observe` and
:meth:`Planner.best_action`) and the next states the model predicts from them, which join the
set. A breadth-first pass from the real states measures how many predicted steps away each
state is; states :data:`HORIZON` or more steps away self-loop (their predicted next states
are not followed), as do next states outside the feature bounds. States that cannot be
reached from a real state are left out of planning (their values stay as they are).

Each state's prediction for every action is asked of the model once and cached;
:meth:`TabularPlanner.plan_on_new_model` drops the cache so that every state is asked again.
The algorithms (value iteration, policy iteration, prioritized sweeping) plan on the flat
arrays :class:`Transitions` built from the cache, within a loop cap and a wall-time cap.
"""

from __future__ import annotations

import time
from abc import abstractmethod
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np

from rl_agent.models.model import Model
from rl_agent.planners.base import Discretizer, Planner
from rl_common import Experience
from rl_common.experience import as_state
from rl_common.seeding import SeedLike, make_rng

#: States this many predicted steps (or more) from every real state self-loop.
HORIZON = 100
#: Planning stops once no value changes by more than this in a sweep.
CONVERGENCE = 1e-4
#: Actions whose values are within this of the best are tied (broken at random).
TIE_TOLERANCE = 1e-4
#: Slack on the feature bounds before a predicted next state counts as out of range.
BOUND_SLACK = 1e-6
#: Upper bound on the Q values of a new state (drawn uniformly from [0, Q_INIT)).
Q_INIT = 0.01

StateKey = tuple[float, ...]


@dataclass(frozen=True)
class _Outcome:
    """The cached prediction for one state and action."""

    reward: float
    #: Probability that the episode goes on (1 - termination probability).
    cont: float
    #: Predicted next states (discretised); None for one outside the feature bounds.
    next_keys: tuple[StateKey | None, ...]
    probs: np.ndarray


@dataclass(frozen=True)
class Transitions:
    """The planning problem in flat arrays, one row per (active state, action).

    Row ``i * num_actions + a`` is action ``a`` in state ``active[i]``; its possible next
    states are ``next_ids[ptr[row]:ptr[row + 1]]`` with probabilities ``probs`` (already
    weighted by the probability that the episode goes on, so a row ending the episode has
    none).

    Attributes:
        active: table ids of the states planned on.
        ptr: row offsets into ``next_ids`` and ``probs``.
        next_ids: table ids of next states.
        probs: their probabilities times the continuation probability.
        rewards: the expected reward of each row.
    """

    active: np.ndarray
    ptr: np.ndarray
    next_ids: np.ndarray
    probs: np.ndarray
    rewards: np.ndarray


@dataclass(frozen=True)
class PlanStats:
    """What the last planning call did.

    Attributes:
        loops: sweeps (value iteration), improvement steps (policy iteration) or single
            updates (prioritized sweeping) run.
        seconds: wall time of the call, model queries included.
        converged: True if it stopped because values settled, not for its budget.
        states: states planned on.
    """

    loops: int
    seconds: float
    converged: bool
    states: int


@numba.njit(cache=True, nogil=True)
def expected_max(q, ptr, next_ids, probs, row):
    """Return the sum over ``row``'s next states of probability times their max Q."""
    acc = 0.0
    for k in range(ptr[row], ptr[row + 1]):
        acc += probs[k] * q[next_ids[k]].max()
    return acc


@numba.njit(cache=True, nogil=True)
def value_sweeps(q, active, ptr, next_ids, probs, rewards, gamma, sweeps, tol):
    """Run up to ``sweeps`` in-place Bellman sweeps; stop early once the change is < ``tol``.

    Returns the largest change of the last sweep and the number of sweeps run.
    """
    num_actions = q.shape[1]
    err = np.inf
    for done in range(sweeps):
        err = 0.0
        for i in range(active.size):
            s = active[i]
            for a in range(num_actions):
                row = i * num_actions + a
                new = rewards[row] + gamma * expected_max(q, ptr, next_ids, probs, row)
                change = abs(new - q[s, a])
                if change > err:
                    err = change
                q[s, a] = new
        if err < tol:
            return err, done + 1
    return err, sweeps


class TabularPlanner(Planner):
    """A planner over a table of the states seen and predicted so far.

    Subclasses implement :meth:`_solve`, which updates :attr:`q` for the active states of
    :class:`Transitions` before a deadline.

    Args:
        num_actions: number of discrete actions.
        gamma: discount factor in [0, 1].
        max_time: wall-time cap of each planning call, in seconds (> 0).
        discretizer: maps continuous states to bins (each bin planned on at its centre);
            None plans on the states as they are.
        min_state: lower feature bounds; predicted next states below them self-loop.
            Defaults to the discretizer's, else no bound.
        max_state: upper feature bounds (as ``min_state``).
        seed: seed of the one random stream (Q initialisation and tie-breaking).

    Raises:
        ValueError: for ``num_actions`` < 1, ``gamma`` outside [0, 1], ``max_time`` <= 0 or
            bounds of different lengths.
    """

    def __init__(
        self,
        num_actions: int,
        *,
        gamma: float,
        max_time: float,
        discretizer: Discretizer | None,
        min_state: np.ndarray | None,
        max_state: np.ndarray | None,
        seed: SeedLike,
    ) -> None:
        if isinstance(num_actions, bool) or not isinstance(num_actions, (int, np.integer)):
            raise ValueError(f"num_actions must be an int >= 1, got {num_actions!r}")
        if num_actions < 1:
            raise ValueError(f"num_actions must be an int >= 1, got {num_actions!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        if not max_time > 0:
            raise ValueError(f"max_time must be > 0, got {max_time}")
        self.num_actions = int(num_actions)
        self.gamma = float(gamma)
        self.max_time = float(max_time)
        self.discretizer = discretizer
        if discretizer is not None:
            min_state = discretizer.min_state if min_state is None else min_state
            max_state = discretizer.max_state if max_state is None else max_state
        self._lower = None if min_state is None else as_state(min_state, "min_state")
        self._upper = None if max_state is None else as_state(max_state, "max_state")
        if (
            self._lower is not None
            and self._upper is not None
            and self._lower.shape != self._upper.shape
        ):
            raise ValueError("min_state and max_state differ in length")
        self.rng = make_rng(seed)
        self.model: Model | None = None
        self.last_plan = PlanStats(loops=0, seconds=0.0, converged=False, states=0)
        self._ids: dict[StateKey, int] = {}
        self._keys: list[StateKey] = []
        self._real: list[bool] = []
        self._cache: list[tuple[_Outcome, ...] | None] = []
        self._q = np.empty((16, self.num_actions))

    # The Planner interface.

    def set_model(self, model: Model) -> None:
        """Plan on ``model`` from now on (every cached prediction is dropped)."""
        self.model = model
        self._drop_cache()

    def observe(self, experience: Experience) -> None:
        """Add the experience's state (and its next state, unless terminal) as real states."""
        self._add(self.key(experience.state), real=True)
        if not experience.terminal:
            self._add(self.key(experience.next_state), real=True)

    def plan_on_new_model(self) -> None:
        """Ask the model again for every state and re-plan.

        Raises:
            RuntimeError: if no model was set.
        """
        self._drop_cache()
        self._plan()

    def best_action(self, state: np.ndarray, history: Sequence[int] = ()) -> int:
        """Return an action of maximal Q (ties within 1e-4 broken at random).

        A state not planned on yet becomes a real state and is planned from first. The
        history is ignored: these planners plan on states alone.

        Raises:
            RuntimeError: if the state needs planning and no model was set.
        """
        key = self.key(state)
        sid = self._ids.get(key)
        if sid is None or not self._real[sid] or self._cache[sid] is None:
            sid = self._add(key, real=True)
            self._plan()
        q = self._q[sid]
        ties = np.flatnonzero(q >= q.max() - TIE_TOLERANCE)
        return int(ties[0] if ties.size == 1 else self.rng.choice(ties))

    # Introspection.

    @property
    def q(self) -> np.ndarray:
        """The Q table, one row per table id (a view: rows of unseen states are absent)."""
        return self._q[: len(self._keys)]

    @property
    def num_states(self) -> int:
        """Number of states in the table."""
        return len(self._keys)

    def q_values(self, state: np.ndarray) -> np.ndarray | None:
        """Return a copy of the Q values of ``state``'s table entry (None if absent)."""
        sid = self._ids.get(self.key(state))
        return None if sid is None else self._q[sid].copy()

    def key(self, state: np.ndarray) -> StateKey:
        """Return the table key of ``state`` (its bin centre when discretised)."""
        values = as_state(state)
        if self.discretizer is not None:
            values = self.discretizer.snap(values)
        return tuple(values.tolist())

    # Subclass hooks and helpers.

    @abstractmethod
    def _solve(self, transitions: Transitions, deadline: float) -> tuple[int, bool]:
        """Update the Q values of the active states; return (loops run, converged)."""

    def _iterate(
        self, step: Callable[[int], tuple[int, bool]], max_loops: int, deadline: float
    ) -> tuple[int, bool]:
        """Run ``step(n)`` (n loops at most; returns loops run and convergence) in batches.

        Batches grow while they take under 5 ms and shrink above 50 ms, so that the
        deadline is checked often without costing much. Stops at convergence, after
        ``max_loops`` loops or once the deadline has passed.
        """
        loops, batch = 0, 1
        while loops < max_loops and time.perf_counter() < deadline:
            start = time.perf_counter()
            done, converged = step(min(batch, max_loops - loops))
            loops += done
            if converged:
                return loops, True
            took = time.perf_counter() - start
            if took < 0.005:
                batch *= 2
            elif took > 0.05:
                batch = max(1, batch // 2)
        return loops, False

    def _drop_cache(self) -> None:
        self._cache = [None] * len(self._keys)

    def _add(self, key: StateKey, *, real: bool) -> int:
        sid = self._ids.get(key)
        if sid is not None:
            self._real[sid] = self._real[sid] or real
            return sid
        sid = len(self._keys)
        if sid == self._q.shape[0]:
            self._q = np.concatenate([self._q, np.empty_like(self._q)])
        self._q[sid] = self.rng.uniform(0.0, Q_INIT, size=self.num_actions)
        self._ids[key] = sid
        self._keys.append(key)
        self._real.append(real)
        self._cache.append(None)
        return sid

    def _in_range(self, state: np.ndarray) -> bool:
        if self._lower is not None and (state < self._lower - BOUND_SLACK).any():
            return False
        return not (self._upper is not None and (state > self._upper + BOUND_SLACK).any())

    def _query(self, sid: int) -> tuple[_Outcome, ...]:
        state = np.array(self._keys[sid])
        outcomes = []
        for action in range(self.num_actions):
            p = self.model.query(state, action)
            cont = 1.0 - float(p.terminal)
            if cont <= 0.0:
                outcomes.append(_Outcome(float(p.reward), 0.0, (), np.empty(0)))
                continue
            keys = tuple(
                self.key(nxt) if self._in_range(nxt) else None
                for nxt in np.asarray(p.next_states, dtype=np.float64)
            )
            probs = np.asarray(p.probs, dtype=np.float64)
            outcomes.append(_Outcome(float(p.reward), cont, keys, probs))
        return tuple(outcomes)

    def _plan(self) -> None:
        if self.model is None:
            raise RuntimeError("no model to plan on: call set_model first")
        start = time.perf_counter()
        deadline = start + self.max_time
        transitions = self._build(self._expand(deadline))
        loops, converged = self._solve(transitions, deadline)
        self.last_plan = PlanStats(
            loops=loops,
            seconds=time.perf_counter() - start,
            converged=converged,
            states=int(transitions.active.size),
        )

    def _expand(self, deadline: float) -> list[float]:
        """Query uncached states breadth-first from the real ones; return steps away."""
        steps = [np.inf] * len(self._keys)
        queue = deque(sid for sid, real in enumerate(self._real) if real)
        for sid in queue:
            steps[sid] = 0
        while queue:
            sid = queue.popleft()
            if self._cache[sid] is None:
                if time.perf_counter() > deadline:
                    continue
                self._cache[sid] = self._query(sid)
            if steps[sid] >= HORIZON:
                continue
            for outcome in self._cache[sid]:
                for key in outcome.next_keys:
                    if key is None:
                        continue
                    nid = self._add(key, real=False)
                    if nid == len(steps):
                        steps.append(np.inf)
                    if steps[nid] > steps[sid] + 1:
                        steps[nid] = steps[sid] + 1
                        queue.append(nid)
        return steps

    def _build(self, steps: list[float]) -> Transitions:
        """Lay out the cached predictions of the reachable, queried states as arrays."""
        active = [
            sid
            for sid, cached in enumerate(self._cache)
            if cached is not None and steps[sid] < np.inf
        ]
        ptr = [0]
        next_ids: list[int] = []
        probs: list[float] = []
        rewards: list[float] = []
        for sid in active:
            far = steps[sid] >= HORIZON
            for outcome in self._cache[sid]:
                rewards.append(outcome.reward)
                if outcome.cont > 0.0 and far:
                    next_ids.append(sid)
                    probs.append(outcome.cont)
                elif outcome.cont > 0.0:
                    for key, prob in zip(outcome.next_keys, outcome.probs.tolist(), strict=True):
                        next_ids.append(sid if key is None else self._ids[key])
                        probs.append(outcome.cont * prob)
                ptr.append(len(next_ids))
        return Transitions(
            active=np.array(active, dtype=np.int64),
            ptr=np.array(ptr, dtype=np.int64),
            next_ids=np.array(next_ids, dtype=np.int64),
            probs=np.array(probs, dtype=np.float64),
            rewards=np.array(rewards, dtype=np.float64),
        )
