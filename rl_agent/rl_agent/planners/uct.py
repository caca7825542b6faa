"""UCT with eligibility traces (the release's ETUCT planner).

Every search node (a discretised state, plus the last k actions in the delayed variant)
holds a Q value, a visit count and a count per action. With a history of k actions but
states as nodes (the release's plain UCT, as TEXPLORE ran on the car), the model is still
asked with the rollout's last k actions and its predictions are cached per state, history
and action, while the values are shared by every history of a state. A rollout descends
from the root choosing ``argmax_a Q(s, a) + c sqrt(ln N(s) / n(s, a))`` with
``c = 2 max(reward_range, 1) / (1 - gamma)``, samples each successor from the model's
prediction for (node, action), and on the way back updates ``Q(s, a)`` with learning rate
``10 / (n(s, a) + 10)`` -- only at the first occurrence of ``s`` in the path -- passing up
``lambda (r + gamma v) + (1 - lambda) max_a Q(s, a)``.

Continuous states are planned over the bins of a :class:`Discretizer` while the rollout
tracks the true state: the model is asked at the nearest grid point, the predicted change is
added to the true state, and a next state outside the feature bounds leaves the state as
it was.

The rollouts run in one compiled function (:func:`_search`) over flat arrays grouped in
named tables: :class:`Values` (a row per search node), :class:`Predictions` (a row per
prediction key, the state and its history: the cached prediction of every action, whose
outcomes live in one shared pool), :class:`Path` (the current rollout) and a
:data:`COUNTERS` record (sizes, the paused rollout, statistics). Each table finds its rows
through an open-addressing hash table whose hash mixes every bit of the key. For a
:class:`FactoredModel`, bare or in an exploration wrapper, the compiled code asks the
packed forests itself and adds the wrapper's bonus with the wrapper's own compiled code
(:func:`~rl_agent.models.exploration.bonus_reward`); for any other model it pauses when it
lacks a prediction, Python asks the model, and the search resumes where it stopped (so
the algorithm lives in one place).

A model change costs O(1): :meth:`UCT.plan_on_new_model` increments a generation number.
Every row remembers the generation it was last checked at; the first rollout that reaches
it under a newer one drops its cached predictions (re-asked when needed) or caps its counts
(visits at ``MIN_VISITS`` times the actions, each action at ``MIN_VISITS``), which gives
the same counts as the release's capping of every node at every change.

Memory is bounded: each table holds at most ``max_nodes`` rows. Every row carries the
number of the rollout that last used it; a table that is full at the cap drops its least
recently used half (rows compacted, hash table rebuilt in one pass), and the outcome pool,
once full at its cap, drops the predictions of the least recently used half of the rows.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from rl_agent.models.exploration import (
    NO_BONUS,
    NO_EXPLORATION,
    UNKNOWN,
    Bonus,
    bonus_reward,
    packed_form,
    with_bonus,
)
from rl_agent.models.factored import FactoredModel
from rl_agent.models.model import Model, unknown_prediction
from rl_agent.models.packed import PackedModel, known_views, query_packed
from rl_agent.planners.base import Discretizer, Planner
from rl_common import EnvDescription
from rl_common.experience import check_num_actions
from rl_common.seeding import SeedLike, make_rng

#: Visit cap per node (times the number of actions) and per action after a model change.
MIN_VISITS = 10
#: Root actions whose Q is within this of the best are tied (broken at random).
TIE = 1e-4
#: Bytes that the default ``max_nodes`` allows the value table, the prediction table and
#: the outcome pool together.
TABLE_BUDGET = 32 * 2**20
#: The outcome pool's cap, in outcomes per prediction row of the cap.
POOL_PER_ROW = 8
#: Rows each table starts with.
_FIRST_ROWS = 1024
_HASH_SEED = np.uint64(0x9E3779B97F4A7C15)

# Why _search returned.
_DONE, _FULL_TABLE, _FULL_POOL, _NEED = 0, 1, 2, 3

#: The search's counters, one record (kept between calls, so that a paused rollout
#: resumes where it stopped).
COUNTERS = np.dtype([
    ("generation", np.int64),   # model version: rows checked at an older one are stale
    ("clock", np.int64),        # rollouts started so far: the last-used stamp of rows
    ("rollouts", np.int64),     # rollouts finished in the current best_action call
    ("active", np.int64),       # 1 while a rollout is under way (paused or running)
    ("depth", np.int64),        # the rollout's current depth
    ("n_values", np.int64),     # rows in use
    ("n_preds", np.int64),
    ("pool_used", np.int64),    # outcome slots in use (current or stale)
    ("need_row", np.int64),     # _NEED: the prediction row and action to ask the model for
    ("need_act", np.int64),
    ("need_pool", np.int64),    # _FULL_POOL: outcomes of the prediction that did not fit
    ("total_rollouts", np.int64),
    ("steps", np.int64),        # simulated transitions
    ("queries", np.int64),      # predictions asked of the model (cache misses)
    ("evictions", np.int64),
    ("interrupted", np.int64),  # set from another thread: return after the rollout under way
])


class Config(NamedTuple):
    """The search's constants (the grid fields are unused without ``track``)."""

    gamma: float
    lam: float
    c: float  # the exploration constant
    max_depth: int
    n_value: int  # length of a value key (state, then the history if delayed)
    track: bool  # continuous: plan on grid points, track the true state within the bounds
    lo: np.ndarray  # grid origin, step width and steps per feature (0: exact)
    width: np.ndarray
    bins: np.ndarray
    lo_bound: np.ndarray
    hi_bound: np.ndarray


class Values(NamedTuple):
    """The search nodes, one row each (``COUNTERS.n_values`` rows in use)."""

    keys: np.ndarray  # (rows, n_value): the grid point, then (delayed) the k past actions
    slots: np.ndarray  # hash table: slot -> row or -1; a power of 2, at least 2 x rows
    q: np.ndarray  # (rows, actions)
    visits: np.ndarray  # (rows,)
    acts: np.ndarray  # (rows, actions)
    onpath: np.ndarray  # (rows,): occurrences in the current rollout
    checked: np.ndarray  # (rows,): generation at which the counts were last capped
    used: np.ndarray  # (rows,): clock of the last rollout that reached the node


class Predictions(NamedTuple):
    """The cached predictions, a row per state and history (``n_preds`` rows in use)."""

    keys: np.ndarray  # (rows, features + k): the grid point, then the k past actions (-1 none)
    slots: np.ndarray  # hash table, as Values.slots
    off: np.ndarray  # (rows, actions): first outcome in the pool, -1 if not asked
    size: np.ndarray  # (rows, actions): number of outcomes
    reward: np.ndarray  # (rows, actions)
    terminal: np.ndarray  # (rows, actions): termination probability
    checked: np.ndarray  # (rows,): generation the predictions were asked at
    used: np.ndarray  # (rows,): clock of the last rollout that reached the row
    pool_s: np.ndarray  # (pool, features): outcome states
    pool_p: np.ndarray  # (pool,): outcome probabilities


class Path(NamedTuple):
    """The current rollout: per step the value row, action, reward and learning rate."""

    row: np.ndarray
    act: np.ndarray
    reward: np.ndarray
    lr: np.ndarray
    x: np.ndarray  # the true state reached
    h: np.ndarray  # the last k actions, oldest first (-1 none)


_VALUE_ROWS = ("keys", "q", "visits", "acts", "onpath", "checked", "used")
_PREDICTION_ROWS = ("keys", "off", "size", "reward", "terminal", "checked", "used")


@dataclass(frozen=True)
class SearchStats:
    """Cumulative figures of a planner's search.

    Attributes:
        rollouts: rollouts finished.
        steps: simulated transitions (rollout steps).
        queries: predictions asked of the model (cache misses, re-asks after a model
            change included).
        hits: transitions simulated from a cached prediction.
        value_nodes: search nodes held now.
        prediction_rows: prediction rows held now.
        evictions: times a table dropped its least recently used half, or the pool the
            predictions of the least recently used half of its rows.
        generation: model changes seen (by :meth:`UCT.plan_on_new_model` or
            :meth:`UCT.set_model`).
    """

    rollouts: int
    steps: int
    queries: int
    hits: int
    value_nodes: int
    prediction_rows: int
    evictions: int
    generation: int


@functools.cache
def _stand_in_pack() -> PackedModel:
    """Return the pack that stands in when the model is asked from Python (unused then).

    It is an untrained model's real pack, so that the compiled search sees one type of
    packed model whatever it plans on (with a stand-in of another type, every compiled
    function of the search was compiled twice, the second time at an agent's first state).
    """
    description = EnvDescription(1, [0.0], [1.0], 0.0, 1.0, True, False, "stand-in")
    return FactoredModel(description, n_trees=1).packed


@numba.njit(nogil=True, cache=True)
def _uniform(rng):
    """Return a uniform draw in [0, 1) from the xorshift64* stream ``rng[0]``."""
    x = rng[0]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    rng[0] = x
    out = x * np.uint64(2685821657736338717)
    return (out >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@numba.njit(nogil=True, cache=True)
def _mix(x):
    """Return the splitmix64 finaliser of ``x``: every input bit flips about half the output."""
    x ^= x >> np.uint64(30)
    x *= np.uint64(0xBF58476D1CE4E5B9)
    x ^= x >> np.uint64(27)
    x *= np.uint64(0x94D049BB133111EB)
    x ^= x >> np.uint64(31)
    return x


@numba.njit(nogil=True, cache=True)
def _hash(key, n):
    """Return the hash of the float key ``key[:n]``: each word mixed in turn."""
    bits = key.view(np.uint64)
    h = _HASH_SEED
    for i in range(n):
        h = _mix(h ^ bits[i])
    return h


@numba.njit(nogil=True, cache=True)
def _find(keys, slots, key, h):
    """Return the row whose key is ``key[:keys.shape[1]]`` (hash ``h``), else ``-1 - slot``.

    ``slot`` is the empty slot where the key belongs.
    """
    mask = np.uint64(slots.size - 1)
    slot = h & mask
    width = keys.shape[1]
    while True:
        row = slots[slot]
        if row < 0:
            return -1 - np.int64(slot)
        same = True
        for i in range(width):
            if keys[row, i] != key[i]:
                same = False
                break
        if same:
            return row
        slot = (slot + np.uint64(1)) & mask


@numba.njit(nogil=True, cache=True)
def _find_key(keys, slots, key):
    """Return the row of ``key``, or ``-1 - slot`` of the empty slot for it."""
    return _find(keys, slots, key, _hash(key, key.size))


@numba.njit(nogil=True, cache=True)
def _rehash(keys, n_rows, slots):
    """Fill the hash table ``slots`` (a power of 2 in size) with the first ``n_rows`` keys."""
    slots[:] = -1
    for row in range(n_rows):
        slots[-1 - _find_key(keys, slots, keys[row])] = row


@numba.njit(nogil=True, cache=True)
def _cap_counts(values, row, generation):
    """Cap the counts of node ``row`` if a model change came since they were last capped."""
    if values.checked[row] < generation:
        values.checked[row] = generation
        n_act = values.acts.shape[1]
        values.visits[row] = min(values.visits[row], MIN_VISITS * n_act)
        for a in range(n_act):
            values.acts[row, a] = min(values.acts[row, a], MIN_VISITS)


@numba.njit(nogil=True, cache=True)
def _add_value_row(values, slot, key, c, rng):
    """Add a fresh node keyed by the start of ``key`` in hash slot ``slot``; return its row."""
    row = c.n_values
    c.n_values += 1
    values.slots[slot] = row
    for i in range(values.keys.shape[1]):
        values.keys[row, i] = key[i]
    for a in range(values.q.shape[1]):
        values.q[row, a] = 0.01 * _uniform(rng)
        values.acts[row, a] = 1
    values.visits[row] = 1
    values.onpath[row] = 0
    values.checked[row] = c.generation
    return row


@numba.njit(nogil=True, cache=True)
def _add_prediction_row(preds, slot, key, c):
    """Add an empty prediction row for ``key`` in hash slot ``slot``; return the row."""
    row = c.n_preds
    c.n_preds += 1
    preds.slots[slot] = row
    preds.keys[row, :] = key
    preds.off[row, :] = -1
    preds.checked[row] = c.generation
    return row


@numba.njit(nogil=True, cache=True)
def _snap(value, lo, width, bins):
    """Return the grid point nearest to ``value`` (``bins`` 0: ``value`` itself)."""
    if bins > 0 and width > 0:
        idx = np.floor((value - lo) / width + 0.5)  # as Discretizer.snap
        value = lo + min(max(idx, 0.0), float(bins)) * width
    return value + 0.0  # folds -0.0 into 0.0 for the hash


@numba.njit(nogil=True, cache=True)
def _make_key(x, hist, cfg, key):
    """Write the key of true state ``x`` and history ``hist`` (the grid point) into ``key``."""
    n = x.size
    for f in range(n):
        key[f] = _snap(x[f], cfg.lo[f], cfg.width[f], cfg.bins[f])
    for j in range(hist.size):
        key[n + j] = hist[j]


@numba.njit(nogil=True, cache=True)
def _store(preds, row, a, states, probs, reward, terminal, c):
    """Cache a prediction for ``(row, a)`` at the pool's end (room is checked before)."""
    start = c.pool_used
    m = probs.size
    preds.pool_s[start : start + m] = states
    preds.pool_p[start : start + m] = probs
    preds.off[row, a], preds.size[row, a] = start, m
    preds.reward[row, a], preds.terminal[row, a] = reward, terminal
    c.pool_used = start + m
    c.queries += 1


@numba.njit(nogil=True, cache=True)
def _ask_packed(model, bonus, preds, row, a, x_in, c):
    """Ask the packed model for ``(row, a)``, add ``bonus``, cache it; False if no room."""
    n_feat = preds.pool_s.shape[1]
    k = preds.keys.shape[1] - n_feat
    n_act = preds.off.shape[1]
    x_in[:] = 0.0
    x_in[:n_feat] = preds.keys[row, :n_feat]
    for j in range(k):
        past = int(preds.keys[row, n_feat + j])
        if past >= 0:
            x_in[n_feat + j * n_act + past] = 1.0
    x_in[n_feat + k * n_act + a] = 1.0
    states, probs, reward, terminal, confidence = query_packed(model, x_in)
    if bonus.mode != NO_BONUS:
        known = bonus.mode == UNKNOWN and known_views(model.views, x_in)
        reward, terminal = bonus_reward(bonus, x_in[:n_feat], a, reward, terminal, confidence,
                                        known)
    if c.pool_used + probs.size > preds.pool_p.size:
        c.need_pool = probs.size
        return False
    _store(preds, row, a, states, probs, reward, terminal, c)
    return True


@numba.njit(nogil=True, cache=True)
def _backup(cfg, values, path, last, value, terminal):
    """Back a rollout up from step ``last``; ``value`` is the leaf's max Q, else unused.

    A terminal last step always updates its Q; its passed-up value is mixed with max Q
    like every other first occurrence (the original passed the bare reward up, which with
    lambda < 1 undervalues states before a random termination).
    """
    q, visits, acts, onpath = values.q, values.visits, values.acts, values.onpath
    gamma, lam = cfg.gamma, cfg.lam
    i = last
    if terminal:
        row, a = path.row[i], path.act[i]
        q[row, a] += path.lr[i] * (path.reward[i] - q[row, a])
        visits[row] += 1
        acts[row, a] += 1
        value = path.reward[i]
        if onpath[row] == 0 and lam < 1.0:
            value = lam * value + (1.0 - lam) * _max_q(q, row)
        i -= 1
    while i >= 0:
        row, a = path.row[i], path.act[i]
        target = path.reward[i] + gamma * value
        if onpath[row] == 1:
            q[row, a] += path.lr[i] * (target - q[row, a])
            visits[row] += 1
            acts[row, a] += 1
            if lam < 1.0:
                target = lam * target + (1.0 - lam) * _max_q(q, row)
        onpath[row] -= 1
        value = target
        i -= 1


@numba.njit(nogil=True, cache=True)
def _max_q(q, row):
    best = q[row, 0]
    for a in range(1, q.shape[1]):
        best = max(best, q[row, a])
    return best


@numba.njit(nogil=True, cache=True)
def _ucb_action(values, row, c):
    """Return the action of node ``row`` with the largest upper confidence bound."""
    log_n = np.log(values.visits[row])
    a = 0
    best = -np.inf
    for b in range(values.q.shape[1]):
        bound = values.q[row, b] + c * np.sqrt(log_n / values.acts[row, b])
        if bound > best:
            best, a = bound, b
    return a


@numba.njit(nogil=True, cache=True)
def _finish(c):
    """End the rollout under way."""
    c.active = 0
    c.rollouts += 1
    c.total_rollouts += 1


@numba.njit(nogil=True, cache=True)
def _search(model, bonus, use_packed, cfg, values, preds, path, counters, root_x, root_h,
            target, rng):
    """Run rollouts from the root until ``counters[0].rollouts`` reaches ``target``.

    Also ``_DONE`` (early) at the end of a rollout while ``counters[0].interrupted`` is set.

    Returns why it stopped: ``_DONE``; ``_FULL_TABLE`` (a table has no free row for the
    state reached); ``_FULL_POOL`` (the pool cannot take a prediction of ``need_pool``
    outcomes); ``_NEED`` (no packed model to ask for the prediction of ``(need_row,
    need_act)``). Otherwise the rollout under way resumes at the next call.

    A compiled call that LLVM does not inline costs an atomic reference count for each
    array it takes (each field of a NamedTuple too): the old search spent most of its
    time in them. So the step is written out here, but for small helpers (sampling the
    successor as a helper made Taxi's search twice as slow).
    """
    c = counters[0]
    n_feat = root_x.size
    k = root_h.size
    n_act = values.q.shape[1]
    n_value = cfg.n_value
    x, h = path.x, path.h
    key = np.empty(n_feat + k)
    x_in = np.zeros(n_feat + (k + 1) * n_act)
    while True:
        if c.active == 0:
            if c.rollouts >= target or c.interrupted:
                return _DONE
            c.clock += 1
            x[:] = root_x
            h[:] = root_h
            c.depth = 0
            c.active = 1
        # the rows of the state reached, added if new, refreshed if stale
        if c.n_values == values.keys.shape[0] or c.n_preds == preds.keys.shape[0]:
            return _FULL_TABLE
        _make_key(x, h, cfg, key)
        hp = _hash(key, key.size)
        hv = hp if n_value == key.size else _hash(key, n_value)
        row = _find(preds.keys, preds.slots, key, hp)
        if row < 0:
            row = _add_prediction_row(preds, -1 - row, key, c)
        elif preds.checked[row] < c.generation:
            preds.off[row, :] = -1
            preds.checked[row] = c.generation
        preds.used[row] = c.clock
        vrow = _find(values.keys, values.slots, key, hv)
        if vrow < 0:
            vrow = _add_value_row(values, -1 - vrow, key, c, rng)
        elif values.checked[vrow] < c.generation:
            _cap_counts(values, vrow, c.generation)
        values.used[vrow] = c.clock
        depth = c.depth
        if depth > cfg.max_depth:
            _backup(cfg, values, path, depth - 1, _max_q(values.q, vrow), False)
            _finish(c)
            continue
        a = _ucb_action(values, vrow, cfg.c)
        if preds.off[row, a] < 0:
            if not use_packed:
                c.need_row, c.need_act = row, a
                return _NEED
            if not _ask_packed(model, bonus, preds, row, a, x_in, c):
                return _FULL_POOL
        c.steps += 1
        path.row[depth], path.act[depth] = vrow, a
        path.reward[depth] = preds.reward[row, a]
        path.lr[depth] = 10.0 / (values.acts[vrow, a] + 10.0)
        if _uniform(rng) < preds.terminal[row, a]:
            _backup(cfg, values, path, depth, 0.0, True)
            _finish(c)
            continue
        # sample the successor; continuous: add the predicted change, unless out of bounds
        u = _uniform(rng)
        off, n_out = preds.off[row, a], preds.size[row, a]
        pick = off + n_out - 1
        total = 0.0
        for j in range(off, off + n_out):
            total += preds.pool_p[j]
            if u <= total:
                pick = j
                break
        if cfg.track:
            inside = True
            for f in range(n_feat):
                nxt = x[f] + preds.pool_s[pick, f] - preds.keys[row, f]
                if nxt < cfg.lo_bound[f] or nxt > cfg.hi_bound[f]:
                    inside = False
            if inside:
                for f in range(n_feat):
                    x[f] = x[f] + preds.pool_s[pick, f] - preds.keys[row, f]
        else:
            for f in range(n_feat):
                x[f] = preds.pool_s[pick, f]
        values.onpath[vrow] += 1
        if k > 0:
            for j in range(k - 1):
                h[j] = h[j + 1]
            h[k - 1] = a
        c.depth = depth + 1


@numba.njit(nogil=True, cache=True)
def _live_outcomes(preds, n_rows, generation):
    """Drop the predictions of rows checked at an older generation; count the others' outcomes."""
    live = 0
    for row in range(n_rows):
        if preds.checked[row] < generation:
            preds.off[row, :] = -1
        for a in range(preds.off.shape[1]):
            if preds.off[row, a] >= 0:
                live += preds.size[row, a]
    return live


@numba.njit(nogil=True, cache=True)
def _compact_pool(preds, n_rows, pool_s, pool_p):
    """Copy every cached prediction's outcomes, row by row, to the start of a new pool.

    Returns the number of outcomes copied.
    """
    pos = 0
    for row in range(n_rows):
        for a in range(preds.off.shape[1]):
            start, m = preds.off[row, a], preds.size[row, a]
            if start >= 0:
                pool_s[pos : pos + m] = preds.pool_s[start : start + m]
                pool_p[pos : pos + m] = preds.pool_p[start : start + m]
                preds.off[row, a] = pos
                pos += m
    return pos


def default_max_nodes(n_features: int, value_key: int, prediction_key: int,
                      num_actions: int, max_depth: int) -> int:
    """Return the rows per table that :data:`TABLE_BUDGET` allows (a power of 2).

    ``value_key`` and ``prediction_key`` are the tables' key lengths. The count is at
    least :func:`min_nodes` of ``max_depth``.
    """
    slot = 2 * 8  # two hash slots per row
    value_row = 8 * (value_key + 2 * num_actions + 4) + slot
    prediction_row = 8 * (prediction_key + 4 * num_actions + 2) + slot
    pool_row = POOL_PER_ROW * 8 * (n_features + 1)
    rows = TABLE_BUDGET // (value_row + prediction_row + pool_row)
    return max(1 << (int(rows).bit_length() - 1), min_nodes(max_depth))


def min_nodes(max_depth: int) -> int:
    """Return the smallest cap for rollouts of ``max_depth`` steps.

    A rollout reaches at most ``max_depth + 2`` rows, and eviction keeps half the cap: the
    rows of the rollout under way, the most recently used, must fit in it.
    """
    return 2 * (max_depth + 2)


class UCT(Planner):
    """UCT with eligibility traces over a learned model (see the module docstring).

    Args:
        num_actions: number of discrete actions.
        gamma: discount factor, in [0, 1).
        lambda_: eligibility-trace weight of the sampled return against max Q, in [0, 1].
        reward_range: largest minus smallest one-step reward (scales the exploration).
        max_depth: rollouts stop after this depth and return the node's max Q.
        max_rollouts: rollouts per call of :meth:`best_action` at most.
        max_time: seconds per call of :meth:`best_action` at most (None: no time limit,
            only ``max_rollouts``, for reproducible runs).
        discretizer: bins of continuous features (None: states are used as they are).
        history: k, the number of past actions the model is asked with (delayed
            domains): ``query(state, action, history)``, as a :class:`FactoredModel` with
            the same k answers.
        delayed: put the k past actions in the search nodes too (the release's
            ``delayeduct``); otherwise a node is a state, its values shared by every
            history (the release's ``uct``).
        max_nodes: rows each of the node table and the prediction table holds at most
            (0: as many as :data:`TABLE_BUDGET` allows, :func:`default_max_nodes`: 32,768
            for 4 features and 7 actions, about 26 MB); at least :func:`min_nodes`.
        clock: the clock that ``max_time`` is measured on.
        seed: seed of the planner's random stream.

    Raises:
        ValueError: for out-of-range arguments.
    """

    def __init__(
        self,
        num_actions: int,
        *,
        gamma: float = 0.99,
        lambda_: float = 0.1,
        reward_range: float = 1.0,
        max_depth: int = 200,
        max_rollouts: int = 500000,
        max_time: float | None = 0.1,
        discretizer: Discretizer | None = None,
        history: int = 0,
        delayed: bool = False,
        max_nodes: int = 0,
        clock: Callable[[], float] = time.perf_counter,
        seed: SeedLike = None,
    ) -> None:
        check_num_actions(num_actions)  # its tables hold values per node and action
        if not 0.0 <= gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {gamma}")
        if not 0.0 <= lambda_ <= 1.0:
            raise ValueError(f"lambda_ must be in [0, 1], got {lambda_}")
        if max_depth < 0 or max_rollouts < 1 or history < 0:
            raise ValueError("need max_depth >= 0, max_rollouts >= 1 and history >= 0")
        if max_time is not None and max_time <= 0:
            raise ValueError(f"max_time must be positive or None, got {max_time}")
        if max_nodes < 0 or 0 < max_nodes < min_nodes(max_depth):
            raise ValueError(f"max_nodes must be 0 or >= 2 * (max_depth + 2) = "
                             f"{min_nodes(max_depth)}, got {max_nodes}")
        self.num_actions = int(num_actions)
        self.gamma = float(gamma)
        self.lambda_ = float(lambda_)
        self.exploration = 2.0 * max(float(reward_range), 1.0) / (1.0 - self.gamma)
        self.max_depth = int(max_depth)
        self.max_rollouts = int(max_rollouts)
        self.max_time = max_time
        self.discretizer = discretizer
        self.history = int(history)
        self.delayed = bool(delayed)
        self.max_nodes = int(max_nodes)
        self.clock = clock
        self.rng = make_rng(seed)
        self._rng_state = self.rng.integers(1, 2**63, size=1, dtype=np.uint64)
        self.model: Model | None = None
        #: Rollouts run by the last call of :meth:`best_action`.
        self.last_rollouts = 0
        self._n_features = -1
        self._counters = np.zeros(1, dtype=COUNTERS)
        self._pool_cap = 0
        self._snapshot: tuple[PackedModel | None, Bonus] | None = None
        self._snapshot_mode = False

    def set_model(self, model: Model) -> None:
        """Plan on ``model`` from now on (a model change: keeps the Q values)."""
        self.model = model
        self.plan_on_new_model()

    def plan_on_new_model(self) -> None:
        """Mark the model as changed, in O(1).

        Each node's counts are capped, and each cached prediction re-asked, when a rollout
        next reaches it.
        """
        self._counters[0]["generation"] += 1

    @property
    def stats(self) -> SearchStats:
        """The search's cumulative figures (see :class:`SearchStats`)."""
        c = self._counters[0]
        return SearchStats(
            rollouts=int(c["total_rollouts"]),
            steps=int(c["steps"]),
            queries=int(c["queries"]),
            hits=int(c["steps"] - c["queries"]),
            value_nodes=int(c["n_values"]),
            prediction_rows=int(c["n_preds"]),
            evictions=int(c["evictions"]),
            generation=int(c["generation"]),
        )

    def best_action(self, state: np.ndarray, history: Sequence[int] = ()) -> int:
        """Run rollouts from ``state`` within budget; return argmax Q (ties at random).

        ``history`` holds the last actions, oldest first (only the last k are used).

        Raises:
            RuntimeError: if no model was set.
            ValueError: for a state of the wrong length or a history action out of range.
        """
        root_x, root_h = self._begin(state, history)
        c = self._counters[0]
        if self.max_time is None:
            self._run(root_x, root_h, self.max_rollouts)
        else:
            start = self.clock()
            chunk = 1
            while c["rollouts"] < self.max_rollouts and not c["interrupted"]:
                done = int(c["rollouts"])
                self._run(root_x, root_h, min(self.max_rollouts, done + chunk))
                elapsed = self.clock() - start
                left = self.max_time - elapsed
                if left <= 0:
                    break
                rate = (done + chunk) / max(elapsed, 1e-9)
                chunk = max(1, min(4 * chunk, int(rate * left / 4)))
        self.last_rollouts = int(c["rollouts"])
        return self.greedy_action(state, history)

    def search(self, state: np.ndarray, history: Sequence[int], rollouts: int) -> None:
        """Run ``rollouts`` rollouts from ``state`` and choose nothing (the planning thread).

        Raises:
            RuntimeError: if no model was set.
            ValueError: as :meth:`best_action`.
        """
        root_x, root_h = self._begin(state, history)
        self._run(root_x, root_h, rollouts)
        self.last_rollouts = int(self._counters[0]["rollouts"])

    def set_interrupted(self, on: bool) -> None:
        """Stop searches after their rollout under way while ``on`` (a new one runs none).

        For another thread than the searching one (:meth:`search`, :meth:`best_action`): the
        real-time planner's acting thread stops a chunk of rollouts that outlasts an
        action's deadline, then turns it off once it holds the search.
        """
        self._counters[0]["interrupted"] = int(on)

    def greedy_action(self, state: np.ndarray, history: Sequence[int] = ()) -> int:
        """Return argmax Q of ``state``'s node (ties at random), searching nothing.

        A state the search never reached gets a uniformly random action.

        Raises:
            ValueError: as :meth:`best_action`.
        """
        q = self.q_values(state, history)
        if q is None:
            return int(self.rng.integers(self.num_actions))
        ties = np.flatnonzero(q >= q.max() - TIE)
        return int(self.rng.choice(ties))

    def plan_on_packed(self, form: tuple[PackedModel | None, Bonus] | None) -> None:
        """Plan on this immutable packed model and bonus from now on (a model change, O(1)).

        The real-time planner's model thread publishes a model's
        :func:`~rl_agent.models.exploration.packed_form` (a :class:`FactoredModel`'s packed
        forests, with an exploration wrapper's bonus); the search then never touches the
        live model, which trains meanwhile. No packed forests (no experience yet) plans on
        the untrained model's answer, stay in place, plus the bonus.
        """
        self._snapshot = form
        self._snapshot_mode = True
        self.plan_on_new_model()

    def _begin(self, state: np.ndarray, history: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Check the root and start a new batch of rollouts; return its state and history."""
        if self.model is None and not self._snapshot_mode:
            raise RuntimeError("set_model must be called before planning")
        root_x, root_h = self._root(state, history)
        c = self._counters[0]
        if c["active"]:  # a rollout interrupted by an exception: drop it
            self._values.onpath[:] = 0
            c["active"] = 0
        c["rollouts"] = 0
        return root_x, root_h

    def q_values(self, state: np.ndarray, history: Sequence[int] = ()) -> np.ndarray | None:
        """Return a copy of the Q values of ``state``'s node (None if it was never seen)."""
        row = self._lookup(state, history)
        return None if row < 0 else self._values.q[row].copy()

    def counts(self, state: np.ndarray, history: Sequence[int] = ()) -> tuple[int, np.ndarray]:
        """Return the visit count and the action counts of ``state``'s node.

        Raises:
            KeyError: if the node was never seen.
        """
        row = self._lookup(state, history)
        if row < 0:
            raise KeyError("state was never seen by the search")
        _cap_counts(self._values, row, self._counters[0]["generation"])
        return int(self._values.visits[row]), self._values.acts[row].copy()

    @property
    def nodes(self) -> np.ndarray:
        """Return every node's key: the discretised state, then (delayed) k past actions."""
        if self._n_features < 0:
            return np.zeros((0, 0))
        return self._values.keys[: self._counters[0]["n_values"]].copy()

    def _root(self, state: np.ndarray, history: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(state, dtype=np.float64).ravel().copy()
        if self._n_features < 0:
            self._allocate(x.size)
        if x.size != self._n_features or not np.isfinite(x).all():
            raise ValueError(f"state must be {self._n_features} finite numbers, got {x.tolist()}")
        h = np.full(self.history, -1.0)
        recent = list(history)[-self.history :] if self.history else []
        for past in recent:
            if not 0 <= past < self.num_actions:
                raise ValueError(f"history action {past} is out of range")
        h[self.history - len(recent) :] = recent
        return x, h

    def _lookup(self, state: np.ndarray, history: Sequence[int]) -> int:
        if self._n_features < 0:
            return -1
        x, h = self._root(state, history)
        key = np.empty(x.size + h.size)
        _make_key(x, h, self._cfg, key)
        key = key[: self._cfg.n_value]
        return int(max(_find_key(self._values.keys, self._values.slots, key), -1))

    def _allocate(self, n_features: int) -> None:
        self._n_features = n_features
        if self.discretizer is not None:
            d = self.discretizer
            if d.min_state.size != n_features:
                raise ValueError(f"the discretizer has {d.min_state.size} features, "
                                 f"states have {n_features}")
            grid = (d.min_state, d.width, d.bins.astype(np.float64))
            bounds = (d.min_state - 1e-6, d.max_state + 1e-6)
        else:
            grid = (np.zeros(n_features),) * 3
            bounds = (np.zeros(n_features),) * 2
        k = self.history
        n_value = n_features + (k if self.delayed else 0)
        self._cfg = Config(self.gamma, self.lambda_, self.exploration, self.max_depth,
                           n_value, self.discretizer is not None, *grid, *bounds)
        if not self.max_nodes:
            self.max_nodes = default_max_nodes(n_features, n_value, n_features + k,
                                               self.num_actions, self.max_depth)
        self._pool_cap = POOL_PER_ROW * self.max_nodes
        rows = min(_FIRST_ROWS, self.max_nodes)
        n_act = self.num_actions
        self._values = Values(
            keys=np.zeros((rows, n_value)),
            slots=np.full(_slots_for(rows), -1, dtype=np.int64),
            q=np.zeros((rows, n_act)),
            visits=np.zeros(rows, dtype=np.int64),
            acts=np.zeros((rows, n_act), dtype=np.int64),
            onpath=np.zeros(rows, dtype=np.int64),
            checked=np.zeros(rows, dtype=np.int64),
            used=np.zeros(rows, dtype=np.int64),
        )
        self._preds = Predictions(
            keys=np.zeros((rows, n_features + k)),
            slots=np.full(_slots_for(rows), -1, dtype=np.int64),
            off=np.full((rows, n_act), -1, dtype=np.int64),
            size=np.zeros((rows, n_act), dtype=np.int64),
            reward=np.zeros((rows, n_act)),
            terminal=np.zeros((rows, n_act)),
            checked=np.zeros(rows, dtype=np.int64),
            used=np.zeros(rows, dtype=np.int64),
            pool_s=np.zeros((rows, n_features)),
            pool_p=np.zeros(rows),
        )
        steps = self.max_depth + 1
        self._path = Path(
            row=np.zeros(steps, dtype=np.int64),
            act=np.zeros(steps, dtype=np.int64),
            reward=np.zeros(steps),
            lr=np.zeros(steps),
            x=np.zeros(n_features),
            h=np.zeros(k),
        )

    def _make_table_room(self) -> None:
        """Grow each full table (doubled, up to the cap), or at the cap evict half of it."""
        c = self._counters[0]
        if c["n_values"] == self._values.keys.shape[0]:
            self._values, recent = self._grown_or_evicted(self._values, "n_values",
                                                          _VALUE_ROWS)
            if recent is not None and c["active"]:  # renumber the rollout's path
                renumbered = np.full(self._values.keys.shape[0], -1, dtype=np.int64)
                renumbered[recent] = np.arange(recent.size)
                depth = int(c["depth"])
                self._path.row[:depth] = renumbered[self._path.row[:depth]]
        if c["n_preds"] == self._preds.keys.shape[0]:
            self._preds, _ = self._grown_or_evicted(self._preds, "n_preds", _PREDICTION_ROWS)

    def _grown_or_evicted(
        self, table: NamedTuple, count: str, fields: tuple[str, ...]
    ) -> tuple[NamedTuple, np.ndarray | None]:
        """Return ``table`` grown, and None; or at the cap, evicted, and the rows it kept.

        Growing doubles the rows (up to the cap). Eviction keeps the most recently used
        half of the rows (ties: the later rows), in their order, at the table's start.
        """
        c = self._counters[0]
        n = int(c[count])
        rows = table.keys.shape[0]
        recent = None
        if rows < self.max_nodes:
            size = min(2 * rows, self.max_nodes)
            grown = {}
            for name in fields:
                old = getattr(table, name)
                new = np.zeros((size, *old.shape[1:]), dtype=old.dtype)
                new[:rows] = old
                grown[name] = new
            grown["slots"] = np.full(_slots_for(size), -1, dtype=np.int64)
            table = table._replace(**grown)
        else:
            keep = self.max_nodes // 2
            recent = np.sort(np.argsort(table.used[:n], kind="stable")[n - keep :])
            for name in fields:
                column = getattr(table, name)
                column[:keep] = column[recent]
            c[count] = n = keep
            c["evictions"] += 1
        _rehash(table.keys, n, table.slots)
        return table, recent

    def _make_pool_room(self, need: int) -> None:
        """Make the pool take ``need`` more outcomes: a new pool with the current ones only.

        The new pool is twice as large (up to its cap) if the current outcomes would fill
        more than half of it; at the cap, the least recently used half of the rows drop
        their predictions instead, then half of the rest, until the outcomes fill at most
        half the pool (predictions of many outcomes, as continuous domains' forests give,
        would otherwise grow the pool past its cap). Only a single prediction larger than
        the cap makes the pool larger.
        """
        c = self._counters[0]
        preds = self._preds
        n_rows = int(c["n_preds"])
        generation = int(c["generation"])
        live = _live_outcomes(preds, n_rows, generation)
        size = preds.pool_p.size
        if live + need > size // 2 and size >= self._pool_cap:
            by_use = np.argsort(preds.used[:n_rows], kind="stable")  # least recent first
            dropped = 0
            while live + need > size // 2 and dropped < n_rows:
                dropped += max(1, (n_rows - dropped) // 2)
                preds.off[by_use[:dropped]] = -1
                live = _live_outcomes(preds, n_rows, generation)
                c["evictions"] += 1
        while live + need > size // 2 and size < self._pool_cap:
            size = min(2 * size, self._pool_cap)
        while live + need > size:  # a prediction larger than the cap allows
            size *= 2
        pool_s = np.empty((size, self._n_features))
        pool_p = np.empty(size)
        c["pool_used"] = _compact_pool(preds, n_rows, pool_s, pool_p)
        self._preds = preds._replace(pool_s=pool_s, pool_p=pool_p)

    def _ask_model(self, row: int, action: int) -> None:
        """Store the model's prediction for the prediction row ``row`` and ``action``."""
        n = self._n_features
        state = self._preds.keys[row, :n].copy()
        if self._snapshot_mode:  # an untrained model's answer (never the live one: it trains)
            prediction = unknown_prediction(state)
            if self._snapshot is not None:
                prediction = with_bonus(self._snapshot[1], state, action, prediction)
        elif self.history:
            past = tuple(int(h) for h in self._preds.keys[row, n:] if h >= 0)
            prediction = self.model.query(state, action, past)
        else:
            prediction = self.model.query(state, action)
        probs = np.ascontiguousarray(prediction.probs, dtype=np.float64)
        states = np.ascontiguousarray(prediction.next_states, dtype=np.float64)
        c = self._counters[0]
        if c["pool_used"] + probs.size > self._preds.pool_p.size:
            self._make_pool_room(probs.size)
        _store(self._preds, row, action, states, probs, float(prediction.reward),
               float(prediction.terminal), c)

    def _run(self, root_x: np.ndarray, root_h: np.ndarray, target: int) -> None:
        form = self._snapshot if self._snapshot_mode else packed_form(self.model)
        packed, bonus = (None, NO_EXPLORATION) if form is None else form
        use_packed = packed is not None
        packed = packed if use_packed else _stand_in_pack()
        c = self._counters[0]
        while True:
            status = _search(packed, bonus, use_packed, self._cfg, self._values, self._preds,
                             self._path, self._counters, root_x, root_h, target,
                             self._rng_state)
            if status == _DONE:
                return
            if status == _NEED:
                self._ask_model(int(c["need_row"]), int(c["need_act"]))
            elif status == _FULL_TABLE:
                self._make_table_room()
            else:
                self._make_pool_room(int(c["need_pool"]))


def _slots_for(rows: int) -> int:
    """Return the hash table size for ``rows`` rows: a power of 2, at least twice as many."""
    return 1 << (2 * rows - 1).bit_length()
