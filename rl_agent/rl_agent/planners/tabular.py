"""Shared machinery of the tabular planners: the state table, the transition arrays, the budgets.

The table holds every state seen so far: the real ones (from :meth:`Planner.observe` and
:meth:`Planner.best_action`) and the next states the model predicts from them, which join the
set. A breadth-first pass from the real states measures how many predicted steps away each
state is; states :data:`HORIZON` or more steps away self-loop (their predicted next states
are not followed), as do next states outside the feature bounds. States that cannot be
reached from a real state are left out of planning (their values stay as they are).

Each state's prediction for every action is asked of the model once and laid out in flat
arrays (:class:`Transitions`, one row per state and action). Re-planning is incremental:
:meth:`TabularPlanner.plan_on_new_model` asks the model again only for the states whose
predictions may have changed (those of the experiences observed since the last plan, for
models whose predictions change only there, see :func:`changes_where_trained`; every state
otherwise), rewrites the rows that differ, and the algorithms start from the values they had
(Q is never reset) and back up only what the changed rows can reach: the states whose rows
changed or that joined the planned set are marked, and a state whose value moves by more
than :data:`CONVERGENCE` marks its predecessors. All of it within a loop cap and a wall-time
cap.
"""

from __future__ import annotations

import time
from abc import abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from rl_agent.models.exploration import ExplorationModel
from rl_agent.models.model import Model, Prediction, unknown_prediction
from rl_agent.models.rmax import RMaxModel
from rl_agent.planners.base import Discretizer, Planner
from rl_common import Experience
from rl_common.experience import as_state, check_num_actions
from rl_common.seeding import SeedLike, make_rng

#: States this many predicted steps (or more) from every real state self-loop.
HORIZON = 100
#: Planning stops once no value changes by more than this (summed over the changes that
#: were not passed on yet).
CONVERGENCE = 1e-4
#: Actions whose values are within this of the best are tied (broken at random).
TIE_TOLERANCE = 1e-4
#: Slack on the feature bounds before a predicted next state counts as out of range.
BOUND_SLACK = 1e-6
#: Upper bound on the Q values of a new state (drawn uniformly from [0, Q_INIT)).
Q_INIT = 0.01
#: Steps of a state that no real state reaches.
UNREACHED = np.iinfo(np.int64).max

StateKey = tuple[float, ...]


def changes_where_trained(model: Model) -> bool:
    """Return True if training ``model`` changes only the predictions of the trained states.

    That holds for the R-MAX counts (each (state, action) pair has its own) and for the
    exploration bonuses that depend on the pair or state alone; not for generalising models
    (trees) or the novelty bonus (a distance to every visited state).
    """
    if isinstance(model, ExplorationModel):
        return model.mode != "variancenovelty" and changes_where_trained(model.model)
    return isinstance(model, RMaxModel)


class _Stay(Model):
    """A model without data: every action stays in place (it compiles the kernels)."""

    def update(self, experiences: Sequence[Experience]) -> bool:
        return False

    def query(self, state: np.ndarray, action: int) -> Prediction:
        return unknown_prediction(state)

    def copy(self) -> _Stay:
        return self


class Transitions(NamedTuple):
    """The planning problem in flat arrays, one row per (table state, action).

    Row ``s * num_actions + a`` is action ``a`` in state ``s``; its possible next states
    are ``next_ids[start[row]:start[row] + size[row]]`` with probabilities ``probs`` (already
    weighted by the probability that the episode goes on, so a row ending the episode has
    none). A far state's row (see :data:`HORIZON`) is a self-loop.

    Attributes:
        active: table ids of the states planned on, in table order.
        start: first entry of each row in ``next_ids`` and ``probs``.
        size: entries of each row.
        next_ids: table ids of next states.
        probs: their probabilities times the continuation probability.
        rewards: the expected reward of each row.
        pred_ptr: the rows leading to state ``s`` are ``pred_rows[pred_ptr[s]:pred_ptr[s+1]]``.
        pred_rows: rows of active states, grouped by the next states they lead to.
    """

    active: np.ndarray
    start: np.ndarray
    size: np.ndarray
    next_ids: np.ndarray
    probs: np.ndarray
    rewards: np.ndarray
    pred_ptr: np.ndarray
    pred_rows: np.ndarray


@dataclass(frozen=True)
class PlanStats:
    """What the last planning call did.

    Attributes:
        loops: sweeps (value iteration), improvement steps (policy iteration) or single
            updates (prioritized sweeping) run.
        updates: single (state, action) backups run.
        seconds: wall time of the call, model queries included.
        converged: True if it stopped because values settled, not for its budget.
        states: states planned on.
    """

    loops: int
    updates: int
    seconds: float
    converged: bool
    states: int


@numba.njit(cache=True, nogil=True)
def backup(t, q, gamma, row):
    """Return ``row``'s reward plus ``gamma`` times its expected next max Q."""
    acc = 0.0
    for k in range(t.start[row], t.start[row] + t.size[row]):
        acc += t.probs[k] * q[t.next_ids[k]].max()
    return t.rewards[row] + gamma * acc


@numba.njit(cache=True, nogil=True)
def mark_predecessors(t, mark, s, num_actions):
    """Mark every active state with a row leading to ``s``."""
    for k in range(t.pred_ptr[s], t.pred_ptr[s + 1]):
        mark[t.pred_rows[k] // num_actions] = True


@numba.njit(cache=True, nogil=True)
def value_sweeps(t, q, mark, drift, gamma, sweeps, tol):
    """Run up to ``sweeps`` in-place Bellman sweeps over the marked active states.

    A sweep backs up every action of each marked state in table order (clearing its mark)
    and adds the change of its max Q to its ``drift``; a drift above ``tol`` marks the
    state's predecessors (later ones within the same sweep) and starts again from 0.

    Returns the sweeps that backed up anything, the backups run and whether no active
    state is left marked (converged).
    """
    num_actions = q.shape[1]
    updates = 0
    for done in range(sweeps):
        touched = False
        for i in range(t.active.size):
            s = t.active[i]
            if not mark[s]:
                continue
            mark[s] = False
            touched = True
            before = q[s].max()
            for a in range(num_actions):
                q[s, a] = backup(t, q, gamma, s * num_actions + a)
            updates += num_actions
            drift[s] += abs(q[s].max() - before)
            if drift[s] > tol:
                drift[s] = 0.0
                mark_predecessors(t, mark, s, num_actions)
        if not touched:
            return done, updates, True
    for i in range(t.active.size):
        if mark[t.active[i]]:
            return sweeps, updates, False
    return sweeps, updates, True


@numba.njit(cache=True, nogil=True)
def _distances(start, size, next_ids, real, queried, far, num_states, num_actions, horizon):
    """Breadth-first steps from the real states (UNREACHED if none reaches a state).

    Only the rows of fully queried states (queried, not far) closer than ``horizon`` are
    followed. Returns the steps and the reached states still to be asked: never queried, or
    queried as far when they are not (or the other way round).
    """
    steps = np.full(num_states, UNREACHED, dtype=np.int64)
    queue = np.empty(num_states, dtype=np.int64)
    tail = 0
    for s in range(num_states):
        if real[s]:
            steps[s] = 0
            queue[tail] = s
            tail += 1
    head = 0
    while head < tail:
        s = queue[head]
        head += 1
        if not queried[s] or far[s] or steps[s] >= horizon:
            continue
        for row in range(s * num_actions, (s + 1) * num_actions):
            for k in range(start[row], start[row] + size[row]):
                n = next_ids[k]
                if steps[n] == UNREACHED:
                    steps[n] = steps[s] + 1
                    queue[tail] = n
                    tail += 1
    todo = np.empty(tail, dtype=np.int64)
    count = 0
    for i in range(tail):
        s = queue[i]
        if not queried[s] or far[s] != (steps[s] >= horizon):
            todo[count] = s
            count += 1
    return steps, todo[:count]


@numba.njit(cache=True, nogil=True)
def _activate(steps, queried, active, mark):
    """Flag the reached, queried states as active (marking the newly active); return them."""
    ids = np.empty(steps.size, dtype=np.int64)
    count = 0
    for s in range(steps.size):
        now = steps[s] != UNREACHED and queried[s]
        if now and not active[s]:
            mark[s] = True
        active[s] = now
        if now:
            ids[count] = s
            count += 1
    return ids[:count]


@numba.njit(cache=True, nogil=True)
def _best(q, sid, tol):
    """Return the number of actions of row ``sid`` within ``tol`` of its max, and the first."""
    top = q[sid].max()
    count, first = 0, -1
    for a in range(q.shape[1]):
        if q[sid, a] >= top - tol:
            count += 1
            if first < 0:
                first = a
    return count, first


@numba.njit(cache=True, nogil=True)
def _predecessors(active, start, size, next_ids, num_states, num_actions):
    """Return ``(pred_ptr, pred_rows)``: the active rows leading to each state, once each."""
    edges = 0
    for i in range(active.size):
        edges += size[active[i] * num_actions : (active[i] + 1) * num_actions].sum()
    targets = np.empty(edges, dtype=np.int64)
    sources = np.empty(edges, dtype=np.int64)
    last = np.full(num_states, -1, dtype=np.int64)
    found = 0
    for i in range(active.size):
        for row in range(active[i] * num_actions, (active[i] + 1) * num_actions):
            for k in range(start[row], start[row] + size[row]):
                n = next_ids[k]
                if last[n] != row:
                    last[n] = row
                    targets[found] = n
                    sources[found] = row
                    found += 1
    counts = np.zeros(num_states + 1, dtype=np.int64)
    for e in range(found):
        counts[targets[e] + 1] += 1
    order = np.argsort(targets[:found], kind="mergesort")
    return np.cumsum(counts), sources[:found][order]


@numba.njit(cache=True, nogil=True)
def _compact(start, size, next_ids, probs, num_rows, capacity):
    """Return ``(next_ids, probs, used)`` with the live entries of the rows moved to the front.

    ``start`` is rewritten in place; the new arrays hold ``capacity`` entries.
    """
    new_ids = np.empty(capacity, dtype=np.int64)
    new_probs = np.empty(capacity, dtype=np.float64)
    used = 0
    for row in range(num_rows):
        first = start[row]
        start[row] = used
        for k in range(size[row]):
            new_ids[used] = next_ids[first + k]
            new_probs[used] = probs[first + k]
            used += 1
    return new_ids, new_probs, used


class TabularPlanner(Planner):
    """A planner over a table of the states seen and predicted so far.

    Subclasses implement :meth:`_solve`, which updates :attr:`q` for the active states of
    :class:`Transitions` before a deadline, starting from the states marked in
    :attr:`_mark` (those whose rows changed or that joined the planned set).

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

    #: The classes whose compiled code was loaded or compiled in this process.
    _compiled: set[type] = set()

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
        check_num_actions(num_actions)  # its rows are allocated per action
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
        self.last_plan = PlanStats(loops=0, updates=0, seconds=0.0, converged=False, states=0)
        self._local = False
        self._ids: dict[StateKey, int] = {}
        self._keys: list[StateKey] = []
        capacity = 16
        self._q = np.empty((capacity, self.num_actions))
        #: per state: real; queried (its rows hold a prediction); rows written as a far
        #: self-loop; marked for a backup; drift; planned on.
        self._real = np.zeros(capacity, dtype=np.bool_)
        self._queried = np.zeros(capacity, dtype=np.bool_)
        self._far = np.zeros(capacity, dtype=np.bool_)
        self._mark = np.zeros(capacity, dtype=np.bool_)
        self._drift = np.zeros(capacity)
        self._active = np.zeros(capacity, dtype=np.bool_)
        rows = capacity * self.num_actions
        self._start = np.zeros(rows, dtype=np.int64)
        self._size = np.zeros(rows, dtype=np.int64)
        self._rewards = np.zeros(rows)
        self._next_ids = np.empty(4 * rows, dtype=np.int64)
        self._probs = np.empty(4 * rows)
        self._used = 0
        #: states whose predictions are to be asked again.
        self._stale: set[int] = set()
        #: whether states, real flags or rows changed since the last planning problem.
        self._changed = True
        self._transitions: Transitions | None = None
        if type(self) not in TabularPlanner._compiled:
            TabularPlanner._compiled.add(type(self))
            self._compile()

    def _compile(self) -> None:
        """Plan once on a one-state problem (compiling the code or loading it from the cache).

        So compilation does not take the time budget of a real planning call.
        """
        planner = type(self)(1, max_time=1e9)
        planner.set_model(_Stay())
        planner.best_action(np.zeros(1))
        planner._make_room(0)

    # The Planner interface.

    def set_model(self, model: Model) -> None:
        """Plan on ``model`` from now on (every state's prediction will be asked again)."""
        self.model = model
        self._local = changes_where_trained(model)
        self._stale = set(range(self.num_states))

    def observe(self, experience: Experience) -> None:
        """Add the experience's state (and its next state, unless terminal) as real states.

        The state's predictions are asked again at the next :meth:`plan_on_new_model`.
        """
        sid = self._add(self._key(experience.state), real=True)
        self._stale.add(sid)
        if not experience.terminal:
            self._add(self._key(experience.next_state), real=True)

    def plan_on_new_model(self) -> None:
        """Ask the model again where its predictions may have changed, and re-plan.

        For a model whose predictions change only where it was trained
        (:func:`changes_where_trained`) that is the states of the experiences observed
        since the last call (so every experience the model was trained on must go through
        :meth:`observe`); for any other model, every state.

        Raises:
            RuntimeError: if no model was set.
        """
        if not self._local:
            self._stale = set(range(self.num_states))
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
        if sid is None or not self._real[sid] or not self._queried[sid]:
            sid = self._add(key, real=True)
            self._plan()
        count, first = _best(self._q, sid, TIE_TOLERANCE)
        if count == 1:
            return int(first)
        q = self._q[sid]
        return int(self.rng.choice(np.flatnonzero(q >= q.max() - TIE_TOLERANCE)))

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
        """Return the table key of ``state`` (its bin centre when discretised).

        Raises:
            ValueError: if ``state`` is not a flat sequence of finite numbers.
        """
        return self._key(as_state(state))

    def _key(self, values: np.ndarray) -> StateKey:
        """Return the table key of a checked state (a flat, finite float array)."""
        if self.discretizer is not None:
            values = self.discretizer.snap(values)
        return tuple(values.tolist())

    # Subclass hooks and helpers.

    @abstractmethod
    def _solve(self, transitions: Transitions, deadline: float) -> tuple[int, int, bool]:
        """Update the Q values of the active states; return (loops, backups, converged)."""

    def _iterate(
        self, step: Callable[[int], tuple[int, int, bool]], max_loops: int, deadline: float
    ) -> tuple[int, int, bool]:
        """Run ``step(n)`` (n loops at most; returns loops, backups, convergence) in batches.

        Batches grow while they take under 5 ms and shrink above 50 ms, so that the
        deadline is checked often without costing much. Stops at convergence, after
        ``max_loops`` loops or once the deadline has passed.
        """
        loops, updates, batch = 0, 0, 1
        while loops < max_loops and time.perf_counter() < deadline:
            start = time.perf_counter()
            done, backups, converged = step(min(batch, max_loops - loops))
            loops += done
            updates += backups
            if converged:
                return loops, updates, True
            took = time.perf_counter() - start
            if took < 0.005:
                batch *= 2
            elif took > 0.05:
                batch = max(1, batch // 2)
        return loops, updates, False

    def _add(self, key: StateKey, *, real: bool) -> int:
        sid = self._ids.get(key)
        if sid is not None:
            if real and not self._real[sid]:
                self._real[sid] = True
                self._changed = True
            return sid
        self._changed = True
        sid = len(self._keys)
        if sid == self._q.shape[0]:
            self._grow_states()
        self._q[sid] = self.rng.uniform(0.0, Q_INIT, size=self.num_actions)
        self._ids[key] = sid
        self._keys.append(key)
        self._real[sid] = real
        return sid

    def _grow_states(self) -> None:
        """Double the per-state and per-row arrays (new entries zero)."""

        def doubled(values: np.ndarray) -> np.ndarray:
            out = np.zeros((2 * values.shape[0], *values.shape[1:]), dtype=values.dtype)
            out[: values.shape[0]] = values
            return out

        self._q = doubled(self._q)
        for name in ("_real", "_queried", "_far", "_mark", "_drift", "_active"):
            setattr(self, name, doubled(getattr(self, name)))
        for name in ("_start", "_size", "_rewards"):
            setattr(self, name, doubled(getattr(self, name)))

    def _in_range(self, states: np.ndarray) -> np.ndarray:
        """Return, for each row of ``states``, whether it is within the feature bounds."""
        ok = np.ones(states.shape[0], dtype=np.bool_)
        if self._lower is not None:
            ok &= (states >= self._lower - BOUND_SLACK).all(axis=1)
        if self._upper is not None:
            ok &= (states <= self._upper + BOUND_SLACK).all(axis=1)
        return ok

    def _query(self, sid: int, far: bool) -> None:
        """Ask the model for every action of ``sid``; write its rows, marking it if they changed.

        A far state's rows are self-loops (its next states do not join the table).
        """
        state = np.array(self._keys[sid])
        rows: list[tuple[float, list[int], list[float]]] = []
        for action in range(self.num_actions):
            p = self.model.query(state, action)
            cont = 1.0 - float(p.terminal)
            if cont <= 0.0:
                rows.append((float(p.reward), [], []))
                continue
            if far:
                rows.append((float(p.reward), [sid], [cont]))
                continue
            next_states = np.asarray(p.next_states, dtype=np.float64)
            if next_states.ndim != 2 or not np.isfinite(next_states).all():
                raise ValueError(f"the model predicted next states that are not finite rows: "
                                 f"{next_states.tolist()}")
            inside = self._in_range(next_states).tolist()
            ids = [
                self._add(self._key(nxt), real=False) if ok else sid
                for nxt, ok in zip(next_states, inside, strict=True)
            ]
            probs = (cont * np.asarray(p.probs, dtype=np.float64)).tolist()
            rows.append((float(p.reward), ids, probs))
        changed = not self._queried[sid] or bool(self._far[sid]) != far
        need = sum(len(ids) for _, ids, _ in rows)
        if self._used + need > self._next_ids.size:
            self._make_room(need)
        base = sid * self.num_actions
        for action, (reward, ids, probs) in enumerate(rows):
            row = base + action
            first, size = self._start[row], self._size[row]
            if not changed and (
                self._rewards[row] != reward
                or size != len(ids)
                or self._next_ids[first : first + size].tolist() != ids
                or self._probs[first : first + size].tolist() != probs
            ):
                changed = True
            self._rewards[row] = reward
            self._start[row] = self._used
            self._size[row] = len(ids)
            self._next_ids[self._used : self._used + len(ids)] = ids
            self._probs[self._used : self._used + len(ids)] = probs
            self._used += len(ids)
        self._queried[sid] = True
        self._far[sid] = far
        self._stale.discard(sid)
        if changed:
            self._mark[sid] = True
            self._changed = True

    def _make_room(self, need: int) -> None:
        """Drop the entries of rewritten rows, growing the arrays if still short of ``need``."""
        rows = len(self._keys) * self.num_actions
        live = int(self._size[:rows].sum())
        capacity = max(self._next_ids.size, 2 * (live + need))
        self._next_ids, self._probs, self._used = _compact(
            self._start, self._size, self._next_ids, self._probs, rows, capacity
        )
        self._changed = True

    def _plan(self) -> None:
        if self.model is None:
            raise RuntimeError("no model to plan on: call set_model first")
        start = time.perf_counter()
        deadline = start + self.max_time
        transitions = self._refresh(deadline)
        loops, updates, converged = self._solve(transitions, deadline)
        self.last_plan = PlanStats(
            loops=loops,
            updates=updates,
            seconds=time.perf_counter() - start,
            converged=converged,
            states=int(transitions.active.size),
        )

    def _refresh(self, deadline: float) -> Transitions:
        """Bring the rows up to date and return the planning problem.

        Asks the model again for the stale states, then, until nothing changes, for every
        state within reach that has no prediction or whose far status changed. States
        queries could not reach before the deadline stay out of planning (or, if stale,
        keep their previous prediction until the next call). The problem is built again
        only if states, real states or rows changed.
        """
        for sid in sorted(self._stale):
            if time.perf_counter() > deadline:
                break
            if self._queried[sid]:
                self._query(sid, bool(self._far[sid]))
            else:  # asked for the first time below, if reached
                self._stale.discard(sid)
        if not self._changed and self._transitions is not None:
            return self._transitions
        while True:
            n = len(self._keys)
            steps, todo = _distances(
                self._start, self._size, self._next_ids, self._real, self._queried, self._far,
                n, self.num_actions, HORIZON,
            )
            if todo.size == 0 or time.perf_counter() > deadline:
                break
            for sid in todo.tolist():
                if time.perf_counter() > deadline:
                    break
                self._query(sid, bool(steps[sid] >= HORIZON))
        ids = _activate(steps, self._queried, self._active, self._mark)
        pred_ptr, pred_rows = _predecessors(
            ids, self._start, self._size, self._next_ids, self._q.shape[0], self.num_actions
        )
        self._changed = bool(todo.size)  # states left unqueried at the deadline
        self._transitions = Transitions(
            active=ids,
            start=self._start,
            size=self._size,
            next_ids=self._next_ids,
            probs=self._probs,
            rewards=self._rewards,
            pred_ptr=pred_ptr,
            pred_rows=pred_rows,
        )
        return self._transitions
