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

The rollouts run in one compiled function (:func:`_search`) over flat arrays: one
open-addressing hash table maps value keys (the node's state, plus its history when
delayed) to rows of the Q and count arrays, another maps prediction keys (state and
history) to rows of cached predictions. For a :class:`FactoredModel` the compiled code
asks the packed forests itself; for any other model it pauses when it lacks a prediction,
Python asks the model, and the search resumes where it stopped (so the algorithm lives in
one place).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numba
import numpy as np

from rl_agent.models.factored import FactoredModel
from rl_agent.models.model import Model
from rl_agent.models.packed import PackedModel, query_packed
from rl_agent.planners.base import Discretizer, Planner
from rl_common.seeding import SeedLike, make_rng

#: Visit cap per node (times the number of actions) and per action after a model change.
MIN_VISITS = 10
#: Root actions whose Q is within this of the best are tied (broken at random).
TIE = 1e-4

# Why _search returned.
_DONE, _GROW, _NEED = 0, 1, 2
# Slots of the search context ``ctx`` (kept between calls, so that a paused rollout
# resumes where it stopped).
(_ACTIVE, _DEPTH, _ROW, _ROLLOUTS, _ROWS, _POOL, _NEED_ROW, _NEED_ACT, _NEED_POOL, _VROW,
 _VROWS) = range(11)
_CTX_SIZE = 11
#: Stands in for the packed model when the model is asked from Python (same compiled types).
_EMPTY_PACK = PackedModel(np.zeros(1, dtype=np.int64), np.zeros(1))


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
def _hash(key):
    bits = key.view(np.uint64)
    h = np.uint64(14695981039346656037)
    for i in range(bits.size):
        h = (h ^ bits[i]) * np.uint64(1099511628211)
    h ^= h >> np.uint64(31)
    return h


@numba.njit(nogil=True, cache=True)
def _find(keys, table, key):
    """Return the row of ``key``, or ``-1 - slot`` of the empty slot where it belongs."""
    mask = np.uint64(table.size - 1)
    slot = _hash(key) & mask
    while True:
        row = table[slot]
        if row < 0:
            return -1 - np.int64(slot)
        same = True
        for i in range(key.size):
            if keys[row, i] != key[i]:
                same = False
                break
        if same:
            return row
        slot = (slot + np.uint64(1)) & mask


@numba.njit(nogil=True, cache=True)
def _rehash(keys, n_rows, size):
    """Return a hash table of ``size`` slots (a power of 2) over the first ``n_rows`` keys."""
    table = np.full(size, -1, dtype=np.int64)
    for row in range(n_rows):
        table[-1 - _find(keys, table, keys[row])] = row
    return table


@numba.njit(nogil=True, cache=True)
def _insert(key, keys, table, ctx, count):
    """Return ``(row, new)``: the row of ``key``, added as row ``ctx[count]`` if it is new.

    Room is checked before.
    """
    found = _find(keys, table, key)
    if found >= 0:
        return found, False
    row = ctx[count]
    ctx[count] += 1
    table[-1 - found] = row
    keys[row, :] = key
    return row, True


@numba.njit(nogil=True, cache=True)
def _row_of(key, keys, table, pred_off, ctx):
    """Return the prediction row of ``key``, adding an empty one if it is new."""
    row, new = _insert(key, keys, table, ctx, _ROWS)
    if new:
        pred_off[row, :] = -1
    return row


@numba.njit(nogil=True, cache=True)
def _vrow_of(key, vkeys, vtable, q, visits, acts, ctx, rng):
    """Return the value row of ``key``, adding a fresh node if it is new."""
    row, new = _insert(key, vkeys, vtable, ctx, _VROWS)
    if new:
        for a in range(q.shape[1]):
            q[row, a] = 0.01 * _uniform(rng)
            acts[row, a] = 1
        visits[row] = 1
    return row


@numba.njit(nogil=True, cache=True)
def _make_key(x, hist, lo, width, bins, key):
    """Write the node key of true state ``x`` and history ``hist`` (grid points) into ``key``."""
    n = x.size
    for f in range(n):
        value = x[f]
        if bins[f] > 0 and width[f] > 0:
            idx = np.floor((value - lo[f]) / width[f] + 0.5)  # as Discretizer.snap
            idx = min(max(idx, 0.0), float(bins[f]))
            value = lo[f] + idx * width[f]
        key[f] = value + 0.0  # folds -0.0 into 0.0 for the hash
    for j in range(hist.size):
        key[n + j] = hist[j]


@numba.njit(nogil=True, cache=True)
def _backup(path_row, path_act, path_r, path_lr, last, value, terminal, q, visits, acts,
            onpath, gamma, lam):
    """Back a rollout up from step ``last``; ``value`` is the leaf's max Q, else unused.

    A terminal last step always updates its Q; its passed-up value is mixed with max Q
    like every other first occurrence (the original passed the bare reward up, which with
    lambda < 1 undervalues states before a random termination).
    """
    i = last
    if terminal:
        row, a = path_row[i], path_act[i]
        q[row, a] += path_lr[i] * (path_r[i] - q[row, a])
        visits[row] += 1
        acts[row, a] += 1
        value = path_r[i]
        if onpath[row] == 0 and lam < 1.0:
            value = lam * value + (1.0 - lam) * q[row].max()
        i -= 1
    while i >= 0:
        row, a = path_row[i], path_act[i]
        target = path_r[i] + gamma * value
        if onpath[row] == 1:
            q[row, a] += path_lr[i] * (target - q[row, a])
            visits[row] += 1
            acts[row, a] += 1
            if lam < 1.0:
                target = lam * target + (1.0 - lam) * q[row].max()
        onpath[row] -= 1
        value = target
        i -= 1


@numba.njit(nogil=True, cache=True)
def _search(P, use_packed, target, root_x, root_h, cfg, lo, width, bins, hi_bound, lo_bound,  # noqa: N803, PLR0913
            keys, table, vkeys, vtable, q, visits, acts, onpath, pred_off, pred_len, pred_r,
            pred_t, pool_s, pool_p, ctx, path_row, path_act, path_r, path_lr, cur_x, cur_h,
            rng):
    """Run rollouts until ``ctx[_ROLLOUTS]`` reaches ``target``; return why it stopped.

    ``cfg`` is ``[gamma, lambda, c, max_depth, track, bounded]``. Returns ``_DONE``,
    ``_GROW`` (the node table or the prediction pool is full) or ``_NEED`` (no prediction
    for ``(ctx[_NEED_ROW], ctx[_NEED_ACT])`` and no packed model to ask).
    """
    gamma, lam, c = cfg[0], cfg[1], cfg[2]
    max_depth = int(cfg[3])
    track, bounded = cfg[4] > 0, cfg[5] > 0
    n_feat = root_x.size
    k = root_h.size
    n_act = q.shape[1]
    cap = keys.shape[0]
    vcap = vkeys.shape[0]
    n_value = vkeys.shape[1]
    key = np.empty(n_feat + k)
    nxt = np.empty(n_feat)
    n_in = n_feat + (k + 1) * n_act
    x_in = np.zeros(n_in)
    while True:
        if ctx[_ACTIVE] == 0:
            if ctx[_ROLLOUTS] >= target:
                return _DONE
            if ctx[_ROWS] >= cap or ctx[_VROWS] >= vcap:
                return _GROW
            cur_x[:] = root_x
            cur_h[:] = root_h
            _make_key(cur_x, cur_h, lo, width, bins, key)
            ctx[_ROW] = _row_of(key, keys, table, pred_off, ctx)
            ctx[_VROW] = _vrow_of(key[:n_value], vkeys, vtable, q, visits, acts, ctx, rng)
            ctx[_DEPTH] = 0
            ctx[_ACTIVE] = 1
        row, vrow, depth = ctx[_ROW], ctx[_VROW], ctx[_DEPTH]
        if depth > max_depth:
            _backup(path_row, path_act, path_r, path_lr, depth - 1, q[vrow].max(), False,
                    q, visits, acts, onpath, gamma, lam)
            ctx[_ACTIVE] = 0
            ctx[_ROLLOUTS] += 1
            continue
        if ctx[_ROWS] >= cap or ctx[_VROWS] >= vcap:
            return _GROW
        log_n = np.log(visits[vrow])
        a = 0
        best = -np.inf
        for b in range(n_act):
            value = q[vrow, b] + c * np.sqrt(log_n / acts[vrow, b])
            if value > best:
                best, a = value, b
        if pred_off[row, a] < 0:
            if not use_packed:
                ctx[_NEED_ROW], ctx[_NEED_ACT] = row, a
                return _NEED
            x_in[:] = 0.0
            x_in[:n_feat] = keys[row, :n_feat]
            for j in range(k):
                h = int(keys[row, n_feat + j])
                if h >= 0:
                    x_in[n_feat + j * n_act + h] = 1.0
            x_in[n_feat + k * n_act + a] = 1.0
            states, probs, reward, terminal, _ = query_packed(P, x_in)
            start = ctx[_POOL]
            if start + probs.size > pool_p.size:
                ctx[_NEED_POOL] = start + probs.size
                return _GROW
            pool_s[start : start + probs.size] = states
            pool_p[start : start + probs.size] = probs
            pred_off[row, a], pred_len[row, a] = start, probs.size
            pred_r[row, a], pred_t[row, a] = reward, terminal
            ctx[_POOL] = start + probs.size
        path_row[depth], path_act[depth] = vrow, a
        path_r[depth] = pred_r[row, a]
        path_lr[depth] = 10.0 / (acts[vrow, a] + 10.0)
        if _uniform(rng) < pred_t[row, a]:
            _backup(path_row, path_act, path_r, path_lr, depth, 0.0, True,
                    q, visits, acts, onpath, gamma, lam)
            ctx[_ACTIVE] = 0
            ctx[_ROLLOUTS] += 1
            continue
        u = _uniform(rng)
        off, n_out = pred_off[row, a], pred_len[row, a]
        pick = off + n_out - 1
        total = 0.0
        for j in range(off, off + n_out):
            total += pool_p[j]
            if u <= total:
                pick = j
                break
        if track:
            inside = True
            for f in range(n_feat):
                nxt[f] = cur_x[f] + pool_s[pick, f] - keys[row, f]
                if bounded and (nxt[f] < lo_bound[f] or nxt[f] > hi_bound[f]):
                    inside = False
            if inside:
                cur_x[:] = nxt
        else:
            cur_x[:] = pool_s[pick]
        onpath[vrow] += 1
        if k > 0:
            cur_h[: k - 1] = cur_h[1:].copy()
            cur_h[k - 1] = a
        _make_key(cur_x, cur_h, lo, width, bins, key)
        ctx[_ROW] = _row_of(key, keys, table, pred_off, ctx)
        ctx[_VROW] = _vrow_of(key[:n_value], vkeys, vtable, q, visits, acts, ctx, rng)
        ctx[_DEPTH] = depth + 1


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
        seed: SeedLike = None,
    ) -> None:
        if num_actions < 1:
            raise ValueError(f"num_actions must be >= 1, got {num_actions}")
        if not 0.0 <= gamma < 1.0:
            raise ValueError(f"gamma must be in [0, 1), got {gamma}")
        if not 0.0 <= lambda_ <= 1.0:
            raise ValueError(f"lambda_ must be in [0, 1], got {lambda_}")
        if max_depth < 0 or max_rollouts < 1 or history < 0:
            raise ValueError("need max_depth >= 0, max_rollouts >= 1 and history >= 0")
        if max_time is not None and max_time <= 0:
            raise ValueError(f"max_time must be positive or None, got {max_time}")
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
        self.rng = make_rng(seed)
        self._rng_state = self.rng.integers(1, 2**63, size=1, dtype=np.uint64)
        self.model: Model | None = None
        #: Rollouts run by the last call of :meth:`best_action`.
        self.last_rollouts = 0
        self._n_features = -1

    def set_model(self, model: Model) -> None:
        """Plan on ``model`` from now on (keeps the Q values, drops cached predictions)."""
        self.model = model
        self._drop_predictions()

    def plan_on_new_model(self) -> None:
        """Cap the visit counts and drop every cached prediction (re-asked when needed)."""
        self._drop_predictions()
        if self._n_features < 0:
            return
        rows = self._ctx[_VROWS]
        np.minimum(self._visits[:rows], MIN_VISITS * self.num_actions,
                   out=self._visits[:rows])
        np.minimum(self._acts[:rows], MIN_VISITS, out=self._acts[:rows])

    def _drop_predictions(self) -> None:
        if self._n_features >= 0:
            self._pred_off[: self._ctx[_ROWS]] = -1
            self._ctx[_POOL] = 0

    def best_action(self, state: np.ndarray, history: Sequence[int] = ()) -> int:
        """Run rollouts from ``state`` within budget; return argmax Q (ties at random).

        ``history`` holds the last actions, oldest first (only the last k are used).

        Raises:
            RuntimeError: if no model was set.
            ValueError: for a state of the wrong length or a history action out of range.
        """
        if self.model is None:
            raise RuntimeError("set_model must be called before best_action")
        root_x, root_h = self._root(state, history)
        start = time.perf_counter()
        if self._ctx[_ACTIVE]:  # a rollout interrupted by an exception: drop it
            self._onpath[:] = 0
            self._ctx[_ACTIVE] = 0
        self._ctx[_ROLLOUTS] = 0
        if self.max_time is None:
            self._run(root_x, root_h, self.max_rollouts)
        else:
            chunk = 1
            while self._ctx[_ROLLOUTS] < self.max_rollouts:
                done = int(self._ctx[_ROLLOUTS])
                self._run(root_x, root_h, min(self.max_rollouts, done + chunk))
                elapsed = time.perf_counter() - start
                left = self.max_time - elapsed
                if left <= 0:
                    break
                rate = (done + chunk) / max(elapsed, 1e-9)
                chunk = max(1, min(4 * chunk, int(rate * left / 4)))
        self.last_rollouts = int(self._ctx[_ROLLOUTS])
        q = self.q_values(state, history)
        ties = np.flatnonzero(q >= q.max() - TIE)
        return int(self.rng.choice(ties))

    def q_values(self, state: np.ndarray, history: Sequence[int] = ()) -> np.ndarray | None:
        """Return a copy of the Q values of ``state``'s node (None if it was never seen)."""
        row = self._lookup(state, history)
        return None if row < 0 else self._q[row].copy()

    def counts(self, state: np.ndarray, history: Sequence[int] = ()) -> tuple[int, np.ndarray]:
        """Return the visit count and the action counts of ``state``'s node.

        Raises:
            KeyError: if the node was never seen.
        """
        row = self._lookup(state, history)
        if row < 0:
            raise KeyError("state was never seen by the search")
        return int(self._visits[row]), self._acts[row].copy()

    @property
    def nodes(self) -> np.ndarray:
        """Return every node's key: the discretised state, then (delayed) k past actions."""
        if self._n_features < 0:
            return np.zeros((0, 0))
        return self._vkeys[: self._ctx[_VROWS]].copy()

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
        _make_key(x, h, self._lo, self._width, self._bins, key)
        return int(max(_find(self._vkeys, self._vtable, key[: self._vkeys.shape[1]]), -1))

    def _allocate(self, n_features: int, cap: int = 1024) -> None:
        self._n_features = n_features
        if self.discretizer is not None:
            d = self.discretizer
            if d.min_state.size != n_features:
                raise ValueError(f"the discretizer has {d.min_state.size} features, "
                                 f"states have {n_features}")
            self._lo, self._width = d.min_state, d.width
            self._bins = d.bins.astype(np.float64)
            self._bounds = (d.min_state - 1e-6, d.max_state + 1e-6)
        else:
            self._lo = self._width = self._bins = np.zeros(n_features)
            self._bounds = (np.zeros(n_features), np.zeros(n_features))
        track = float(self.discretizer is not None)
        self._cfg = np.array([self.gamma, self.lambda_, self.exploration, self.max_depth,
                              track, track])
        n_act = self.num_actions
        self._keys = np.zeros((cap, n_features + self.history))
        self._table = np.full(2 * cap, -1, dtype=np.int64)
        self._vkeys = np.zeros((cap, n_features + (self.history if self.delayed else 0)))
        self._vtable = np.full(2 * cap, -1, dtype=np.int64)
        self._q = np.zeros((cap, n_act))
        self._visits = np.zeros(cap, dtype=np.int64)
        self._acts = np.zeros((cap, n_act), dtype=np.int64)
        self._onpath = np.zeros(cap, dtype=np.int64)
        self._pred_off = np.full((cap, n_act), -1, dtype=np.int64)
        self._pred_len = np.zeros((cap, n_act), dtype=np.int64)
        self._pred_r = np.zeros((cap, n_act))
        self._pred_t = np.zeros((cap, n_act))
        self._pool_s = np.zeros((cap, n_features))
        self._pool_p = np.zeros(cap)
        self._ctx = np.zeros(_CTX_SIZE, dtype=np.int64)
        steps = self.max_depth + 1
        self._path_row = np.zeros(steps, dtype=np.int64)
        self._path_act = np.zeros(steps, dtype=np.int64)
        self._path_r = np.zeros(steps)
        self._path_lr = np.zeros(steps)
        self._cur_x = np.zeros(n_features)
        self._cur_h = np.zeros(self.history)

    def _grow_rows(self) -> None:
        """Double the prediction rows, the value rows or both, whichever are full."""

        def grown(a: np.ndarray, fill: float) -> np.ndarray:
            out = np.full((2 * a.shape[0], *a.shape[1:]), fill, dtype=a.dtype)
            out[: a.shape[0]] = a
            return out

        if self._ctx[_ROWS] >= self._keys.shape[0]:
            self._keys = grown(self._keys, 0.0)
            self._pred_off = grown(self._pred_off, -1)
            self._pred_len = grown(self._pred_len, 0)
            self._pred_r = grown(self._pred_r, 0.0)
            self._pred_t = grown(self._pred_t, 0.0)
            self._table = _rehash(self._keys, self._ctx[_ROWS], 2 * self._keys.shape[0])
        if self._ctx[_VROWS] >= self._vkeys.shape[0]:
            self._vkeys = grown(self._vkeys, 0.0)
            self._q = grown(self._q, 0.0)
            self._visits = grown(self._visits, 0)
            self._acts = grown(self._acts, 0)
            self._onpath = grown(self._onpath, 0)
            self._vtable = _rehash(self._vkeys, self._ctx[_VROWS], 2 * self._vkeys.shape[0])

    def _grow_pool(self, needed: int) -> None:
        size = self._pool_p.size
        while size < needed:
            size *= 2
        pool_s = np.zeros((size, self._n_features))
        pool_p = np.zeros(size)
        pool_s[: self._pool_p.size] = self._pool_s
        pool_p[: self._pool_p.size] = self._pool_p
        self._pool_s, self._pool_p = pool_s, pool_p

    def _ask_model(self, row: int, action: int) -> None:
        """Store the model's prediction for the node at ``row`` and ``action``."""
        n = self._n_features
        state = self._keys[row, :n].copy()
        if self.history:
            past = tuple(int(h) for h in self._keys[row, n:] if h >= 0)
            prediction = self.model.query(state, action, past)
        else:
            prediction = self.model.query(state, action)
        m = prediction.probs.size
        start = int(self._ctx[_POOL])
        if start + m > self._pool_p.size:
            self._grow_pool(start + m)
        self._pool_s[start : start + m] = prediction.next_states
        self._pool_p[start : start + m] = prediction.probs
        self._pred_off[row, action], self._pred_len[row, action] = start, m
        self._pred_r[row, action] = prediction.reward
        self._pred_t[row, action] = prediction.terminal
        self._ctx[_POOL] = start + m

    def _run(self, root_x: np.ndarray, root_h: np.ndarray, target: int) -> None:
        model = self.model
        use_packed = isinstance(model, FactoredModel) and model.reward_forest.n_examples > 0
        packed = model.packed if use_packed else _EMPTY_PACK
        hi_bound = self._bounds[1]
        lo_bound = self._bounds[0]
        while True:
            status = _search(
                packed, use_packed, target, root_x, root_h, self._cfg, self._lo, self._width,
                self._bins, hi_bound, lo_bound, self._keys, self._table, self._vkeys,
                self._vtable, self._q, self._visits, self._acts, self._onpath, self._pred_off,
                self._pred_len, self._pred_r, self._pred_t, self._pool_s, self._pool_p, self._ctx,
                self._path_row, self._path_act, self._path_r, self._path_lr, self._cur_x,
                self._cur_h, self._rng_state,
            )
            if status == _DONE:
                return
            if status == _NEED:
                self._ask_model(int(self._ctx[_NEED_ROW]), int(self._ctx[_NEED_ACT]))
            elif (self._ctx[_ROWS] >= self._keys.shape[0]
                  or self._ctx[_VROWS] >= self._vkeys.shape[0]):
                self._grow_rows()
            else:
                self._grow_pool(int(self._ctx[_NEED_POOL]))
