"""A factored model's forests packed into flat arrays, and the compiled query over them.

Asking the forests from Python walks 5 trees for every output and combines their
distributions: tens of microseconds. The planner asks the model at every simulated step,
so a :class:`Packer` concatenates every tree of every forest into one integer and one float
array (:class:`PackedModel`) after each update, and :func:`query_packed` answers a query in
one compiled call that releases the GIL. Both give the same predictions: the forests'
combination and confidence are the compiled helpers of :mod:`rl_agent.models.forest`
(``rl_agent/test/test_packed.py``).

Each output (every feature, the reward, the termination) has ``n_trees`` forest trees plus
a slot for the full-data tree (the SEPARATE combination; an empty tree otherwise).
``weights[o, t]`` is tree t's weight in output o's prediction (:meth:`Forest.weights`); the
forest trees give the confidence.

Packing keeps each tree's arrays (its *segment*) until the tree is replaced, so a repack
after an update that replaced a few trees only concatenates.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from rl_agent.models.flat_tree import FlatTree
from rl_agent.models.forest import combine, continuous_confidence, discrete_confidence

#: Order of the integer and the float arrays inside a :class:`PackedModel`.
INT_FIELDS = ("nodes", "v_lo", "v_hi", "node_off", "leaf_off", "value_off", "coef_off",
              "discrete")
FLOAT_FIELDS = ("leaf_n", "values", "probs", "coef", "weights", "threshold_out", "out_range",
                "params", "bounds")
#: Order of the numbers in the ``params`` array.
PARAMS = ("n_features", "n_trees", "slots", "relative", "episodic", "m", "min_prob", "width",
          "n_inputs", "min_reward", "max_reward", "history", "num_actions")
#: Most next-state branches the scratch space holds without allocating (min_prob 1e-3 keeps
#: at most 1000).
_MAX_ROWS = 4096


class Packed(NamedTuple):
    """The arrays and numbers of a :class:`PackedModel`, by name (views of its two arrays).

    ``nodes`` holds three numbers per node: the test (``2 * input + 1`` for ``x == v``,
    ``2 * input`` for ``x <= v``, -1 at a leaf), the threshold ``v`` (its float64 bits;
    ``node_values`` is the same memory read as floats), and the left child (the right one
    follows it) or, at a leaf, the leaf's index within its tree.
    """

    nodes: np.ndarray
    node_values: np.ndarray
    v_lo: np.ndarray
    v_hi: np.ndarray
    node_off: np.ndarray
    leaf_off: np.ndarray
    value_off: np.ndarray
    coef_off: np.ndarray
    discrete: np.ndarray
    leaf_n: np.ndarray
    values: np.ndarray
    probs: np.ndarray
    coef: np.ndarray
    weights: np.ndarray
    threshold_out: np.ndarray
    out_range: np.ndarray
    bounds: np.ndarray
    n_features: int
    n_trees: int
    slots: int
    relative: bool
    episodic: bool
    m: float
    min_prob: float
    width: int
    n_inputs: int
    min_reward: float
    max_reward: float
    history: int
    num_actions: int


class PackedModel(NamedTuple):
    """Every tree of a factored model in two flat arrays, and the model's generation.

    ``ints`` starts with ``len(INT_FIELDS) + 1`` offsets, then holds the integer arrays of
    :data:`INT_FIELDS` one after the other; ``floats`` likewise (offsets stored as floats)
    for :data:`FLOAT_FIELDS`. Tree ``t`` (output ``o``, slot ``s``: ``t = o * slots + s``)
    has its nodes from ``node_off[t]`` (three numbers each, see :class:`Packed`), its
    leaves from ``leaf_off[t]``; leaf ``j``'s outcomes are ``values``/``probs`` from
    ``value_off[t] + v_lo[j]`` to ``value_off[t] + v_hi[j]`` (discrete trees) and its
    linear model is row ``coef_off[t] + j`` of ``coef`` (``(rows, n_inputs + 1)``,
    flattened; linear trees). ``weights`` is ``(outputs, slots)``, flattened; ``params``
    holds :data:`PARAMS`; ``bounds`` the features' minima then maxima.

    Attributes:
        generation: the model's :attr:`~rl_agent.models.factored.FactoredModel.generation`
            when it was packed (0 for a pack made outside a model).
        views: the arrays by name (:func:`unpack`), made once when packing so that compiled
            callers do not decode them at every query; None: decoded per query. Python
            callers crossing into compiled code pay for every array of it; two arrays cross
            much faster (:func:`query_state` takes those).
    """

    ints: np.ndarray
    floats: np.ndarray
    generation: int = 0
    views: Packed | None = None


class QueryScratch(NamedTuple):
    """Work space of one query, reusable across queries of the same model (one caller).

    ``tree_v``/``tree_p``/``tree_len``: the distribution of each tree of one output;
    ``out_v``/``out_p``/``out_len``/``conf``: each output's combined distribution and
    confidence; ``feat_v``/``feat_p``: one feature's next values; ``states``/``probs``: two
    alternating sets of next-state branches.
    """

    tree_v: np.ndarray
    tree_p: np.ndarray
    tree_len: np.ndarray
    out_v: np.ndarray
    out_p: np.ndarray
    out_len: np.ndarray
    conf: np.ndarray
    feat_v: np.ndarray
    feat_p: np.ndarray
    states: np.ndarray
    probs: np.ndarray


def _node_records(tree: FlatTree) -> np.ndarray:
    """Return the tree's nodes as the three numbers each of :class:`Packed`'s ``nodes``."""
    internal = tree.feature >= 0
    if (tree.right[internal] != tree.left[internal] + 1).any():
        raise ValueError("a packed tree needs every right child right after the left one")
    records = np.empty((tree.n_nodes, 3), dtype=np.int64)
    records[:, 0] = np.where(internal, 2 * tree.feature + tree.equal, -1)
    records[:, 1] = tree.threshold.view(np.int64)
    records[:, 2] = np.where(internal, tree.left, tree.leaf)
    return records.ravel()


def _frequencies(counts: np.ndarray, start: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Return each leaf's outcome counts divided by the leaf's total."""
    return counts / np.repeat(np.add.reduceat(counts, start[:-1]), sizes)


#: The tree of the full-data slot of a forest without one (never modified).
_NO_TREE = FlatTree()


class Packer:
    """Packs a factored model's forests, reusing the pieces of trees not replaced since.

    Each tree slot keeps its pieces of every per-tree array and their sizes (nodes, leaves,
    outcomes, linear-model rows) until another tree takes the slot.
    """

    def __init__(self) -> None:
        self._trees: list[FlatTree | None] = []
        self._ints: list[list[np.ndarray]] = [[], [], []]  # nodes, v_lo, v_hi
        self._floats: list[list[np.ndarray]] = [[], [], [], []]  # leaf_n, values, probs, coef
        self._sizes = np.zeros((4, 0), dtype=np.int64)
        self._widths = np.zeros(0, dtype=np.int64)

    def _place(self, i: int, tree: FlatTree, discrete: bool, n_inputs: int) -> None:
        """Store the pieces of ``tree`` in slot ``i`` (leaf frequencies computed here)."""
        n_leaves = tree.n_leaves
        start = tree.start[: n_leaves + 1]
        sizes = np.diff(start)
        if tree.counts_only_differ(self._trees[i]):  # keep the nodes and the outcomes
            self._trees[i] = tree
            self._floats[0][i] = tree.leaf_n.astype(np.float64)
            if discrete and tree.values.size:
                self._floats[2][i] = _frequencies(tree.counts, start, sizes)
            return
        values = probs = np.zeros(0)
        width = 1
        if discrete and tree.values.size:
            probs = _frequencies(tree.counts, start, sizes)
            values = tree.values
            width = int(sizes.max())
        if discrete or tree.coef.shape != (n_leaves, n_inputs + 1):
            coef = np.zeros((0 if discrete else n_leaves, n_inputs + 1))
        else:
            coef = tree.coef
        self._trees[i] = tree
        for pieces, piece in zip(self._ints, (_node_records(tree), start[:-1], start[1:]),
                                 strict=True):
            pieces[i] = piece
        for pieces, piece in zip(self._floats, (tree.leaf_n.astype(np.float64), values, probs,
                                                coef.ravel()), strict=True):
            pieces[i] = piece
        self._sizes[:, i] = (tree.n_nodes, n_leaves, values.size, coef.shape[0])
        self._widths[i] = width

    def pack(self, model, generation: int = 0) -> PackedModel:  # noqa: ANN001 (FactoredModel)
        """Return the packed arrays of ``model``'s forests, tagged with ``generation``."""
        forests = model.forests
        n_trees = forests[0].n_trees
        slots = n_trees + 1
        if len(self._trees) != slots * len(forests):
            n = slots * len(forests)
            self._trees = [None] * n
            self._ints = [[np.zeros(0, dtype=np.int64)] * n for _ in self._ints]
            self._floats = [[np.zeros(0)] * n for _ in self._floats]
            self._sizes = np.zeros((4, n), dtype=np.int64)
            self._widths = np.ones(n, dtype=np.int64)
        for o, forest in enumerate(forests):
            members = [t.tree for t in forest.trees]
            members.append(forest.full_tree.tree if forest.full_tree is not None else _NO_TREE)
            for s, tree in enumerate(members):
                if self._trees[o * slots + s] is not tree:
                    self._place(o * slots + s, tree, forest.discrete, model.n_inputs)
        node_off, leaf_off, value_off, coef_off = np.cumsum(self._sizes, axis=1) - self._sizes
        desc = model.description
        params = {
            "n_features": model.n_features,
            "n_trees": n_trees,
            "slots": slots,
            "relative": float(model.relative),
            "episodic": float(model.terminal_forest is not None),
            "m": float(forests[0].m),
            "min_prob": model.min_prob,
            "width": int(self._widths.max()),
            "n_inputs": model.n_inputs,
            "min_reward": desc.min_reward,
            "max_reward": desc.max_reward,
            "history": model.history,
            "num_actions": model.num_actions,
        }
        ints = _assemble(
            [*self._ints, [3 * node_off], [leaf_off], [value_off], [coef_off],
             [np.array([int(f.discrete) for f in forests])]],
            np.int64,
        )
        floats = _assemble(
            [*self._floats,
             [np.concatenate([f.weights() for f in forests])],
             [np.array([f.merge_threshold for f in forests])],
             [np.array([f.output_range for f in forests])],
             [np.array([params[k] for k in PARAMS], dtype=np.float64)],
             [desc.min_state, desc.max_state]],
            np.float64,
        )
        # read-only, views included: a pack may be shared with a planning thread, and one
        # type of array (not writable and read-only ones) keeps the compiled code to one
        # specialisation
        ints.flags.writeable = floats.flags.writeable = False
        return PackedModel(ints, floats, generation, unpack(ints, floats))


def _assemble(fields: list[list[np.ndarray]], dtype: type) -> np.ndarray:
    """Return the offsets of the fields, then every field's pieces, in one array."""
    sizes = [sum(p.size for p in pieces) for pieces in fields]
    offsets = np.cumsum([0, *sizes]) + len(fields) + 1
    return np.concatenate([offsets, *(p for pieces in fields for p in pieces)], dtype=dtype)


def pack(model, generation: int = 0) -> PackedModel:  # noqa: ANN001 (FactoredModel)
    """Return the packed arrays of ``model``'s forests (see :class:`Packer`)."""
    return Packer().pack(model, generation)


# --- compiled code -------------------------------------------------------------------------


@numba.njit(nogil=True, cache=True)
def unpack(ints, floats):  # pragma: no cover (compiled)
    """Return the :class:`Packed` views of a :class:`PackedModel`'s two arrays."""
    p = floats[int(floats[7]) : int(floats[8])]
    n_in = int(p[8])
    slots = int(p[2])
    n_out = ints[8] - ints[7]
    nodes = ints[ints[0] : ints[1]]
    return Packed(
        nodes, nodes.view(np.float64), ints[ints[1] : ints[2]], ints[ints[2] : ints[3]],
        ints[ints[3] : ints[4]], ints[ints[4] : ints[5]], ints[ints[5] : ints[6]],
        ints[ints[6] : ints[7]], ints[ints[7] : ints[8]],
        floats[int(floats[0]) : int(floats[1])], floats[int(floats[1]) : int(floats[2])],
        floats[int(floats[2]) : int(floats[3])],
        floats[int(floats[3]) : int(floats[4])].reshape((-1, n_in + 1)),
        floats[int(floats[4]) : int(floats[5])].reshape((n_out, slots)),
        floats[int(floats[5]) : int(floats[6])], floats[int(floats[6]) : int(floats[7])],
        floats[int(floats[8]) : int(floats[9])],
        int(p[0]), int(p[1]), slots, p[3] > 0, p[4] > 0, p[5], p[6], int(p[7]), n_in, p[9],
        p[10], int(p[11]), int(p[12]),
    )


@numba.njit(nogil=True, cache=True)
def _scratch_for(V, rows):  # noqa: N803  # pragma: no cover (compiled)
    """Return a scratch for ``V`` holding ``rows`` next-state branches (more are allocated)."""
    n_out = V.weights.shape[0]
    cap = V.width * V.slots
    return QueryScratch(
        np.empty((V.slots, V.width)), np.empty((V.slots, V.width)),
        np.empty(V.slots, dtype=np.int64), np.empty((n_out, cap)), np.empty((n_out, cap)),
        np.empty(n_out, dtype=np.int64), np.empty(n_out), np.empty(cap), np.empty(cap),
        np.empty((2, rows, V.n_features)), np.empty((2, rows)),
    )


#: Branches of the scratch a single query allocates for itself.
_CALL_ROWS = 16


@numba.njit(nogil=True, cache=True)
def new_scratch(P):  # noqa: N803  # pragma: no cover (compiled)
    """Return a :class:`QueryScratch` for queries of ``P`` (and of models of its shape).

    It holds as many next-state branches as ``min_prob`` lets survive (at most 4096).
    """
    V = unpack(P.ints, P.floats)  # noqa: N806
    rows = _MAX_ROWS if V.min_prob * (_MAX_ROWS - 1) <= 1.0 else int(1.0 / V.min_prob) + 1
    return _scratch_for(V, rows)


@numba.njit(nogil=True, cache=True, inline="always")
def _fits(S, V):  # noqa: N803  # pragma: no cover (compiled)
    return (
        S.tree_v.shape[0] == V.slots
        and S.tree_v.shape[1] >= V.width
        and S.out_v.shape[0] == V.weights.shape[0]
        and S.out_v.shape[1] >= V.width * V.slots
        and S.states.shape[2] == V.n_features
    )


@numba.njit(nogil=True, cache=True, inline="always")
def _leaf_of(nodes, node_values, base, x):  # pragma: no cover (compiled)
    """Return the leaf (numbered within its tree) that ``x`` reaches from node ``base``.

    ``base`` is where the tree's node records start in ``nodes`` (see :class:`Packed`).
    """
    i = base
    while True:
        test = nodes[i]
        if test < 0:
            return nodes[i + 2]
        value = x[test >> 1]
        goes_left = value == node_values[i + 1] if test & 1 else value <= node_values[i + 1]
        i = base + 3 * (nodes[i + 2] + (0 if goes_left else 1))


@numba.njit(nogil=True, cache=True)
def known_views(V, x):  # noqa: N803  # pragma: no cover (compiled)
    """Return True if every forest tree of ``V`` (decoded views) reaches a leaf of >= m examples.

    ``x`` holds the inputs; see :func:`rl_agent.models.factored.known_at`.
    """
    for o in range(V.weights.shape[0]):
        for s in range(V.n_trees):
            t = o * V.slots + s
            j = _leaf_of(V.nodes, V.node_values, V.node_off[t], x)
            if V.leaf_n[V.leaf_off[t] + j] < V.m:
                return False
    return True


@numba.njit(nogil=True, cache=True, inline="always")
def _query(V, S, x):  # noqa: N803, C901  # pragma: no cover (compiled)
    """:func:`query_packed` on decoded views and a scratch that fits them."""
    # Every array once into a local: reading one out of a tuple inside the loops costs
    # reference counting at every access.
    nodes, node_values = V.nodes, V.node_values
    node_off, leaf_off, value_off, coef_off = V.node_off, V.leaf_off, V.value_off, V.coef_off
    v_lo, v_hi, values, probs, coef, leaf_n = V.v_lo, V.v_hi, V.values, V.probs, V.coef, V.leaf_n
    discrete, weights, threshold_out, out_range = (
        V.discrete, V.weights, V.threshold_out, V.out_range
    )
    tree_v, tree_p, tree_len = S.tree_v, S.tree_p, S.tree_len
    out_v, out_p, out_len, conf = S.out_v, S.out_p, S.out_len, S.conf
    n_features, n_trees, slots, n_in = V.n_features, V.n_trees, V.slots, V.n_inputs
    for o in range(weights.shape[0]):
        # every tree's distribution at x, then their combination and confidence
        disc = discrete[o] == 1
        w = weights[o]
        for s in range(slots):
            tree_len[s] = 0
            if s == n_trees and w[s] == 0.0:
                continue  # the full-data slot, unused outside SEPARATE
            t = o * slots + s
            j = _leaf_of(nodes, node_values, node_off[t], x)
            g = leaf_off[t] + j
            if disc:
                lo = value_off[t] + v_lo[g]
                n = v_hi[g] - v_lo[g]
                for i in range(n):
                    tree_v[s, i] = values[lo + i]
                    tree_p[s, i] = probs[lo + i]
                tree_len[s] = n
            elif leaf_n[g] > 0:
                row = coef_off[t] + j
                value = coef[row, n_in]
                for i in range(n_in):
                    value += coef[row, i] * x[i]
                tree_v[s, 0] = value
                tree_p[s, 0] = 1.0
                tree_len[s] = 1
            if n_trees == 1 and s == 0:
                conf[o] = min(1.0, leaf_n[g] / (2.0 * V.m)) if tree_len[0] > 0 else 0.0
        out_len[o] = combine(tree_v, tree_p, tree_len, w, threshold_out[o], out_v[o], out_p[o])
        if n_trees > 1:
            if disc:
                conf[o] = discrete_confidence(tree_v, tree_p, tree_len, n_trees)
            else:
                conf[o] = continuous_confidence(tree_v, tree_p, tree_len, n_trees, out_range[o])
    reward = 0.0
    for q in range(out_len[n_features]):
        reward += out_v[n_features, q] * out_p[n_features, q]
    # a linear leaf can extrapolate past what the domain can pay: keep to its range
    reward = min(max(reward, V.min_reward), V.max_reward)
    terminal = 0.0
    confidence = conf[n_features]
    if V.episodic:
        for q in range(out_len[n_features + 1]):
            terminal += min(1.0, max(0.0, out_v[n_features + 1, q])) * out_p[n_features + 1, q]
        confidence += conf[n_features + 1]
    else:
        confidence += 1.0
    if out_len[0] == 0:  # no feature example yet (only terminal transitions)
        states = np.empty((1, n_features))
        states[0, :] = x[:n_features]
        next_probs = np.ones(1)
    else:
        for i in range(n_features):
            confidence += conf[i]
        states, next_probs = _next_states(V, S, x)
    confidence = min(1.0, max(0.0, confidence / (n_features + 2)))
    return states, next_probs, reward, terminal, confidence


@numba.njit(nogil=True, cache=True, inline="always")
def _next_states(V, S, x):  # noqa: N803  # pragma: no cover (compiled)
    """Return the product of the features' next-value distributions as new arrays.

    Branches less likely than ``min_prob`` are dropped as the product is built, feature by
    feature (the single most likely one is kept when every branch is below); survivors are
    renormalised. Each feature's next values are first kept within its range, equal values
    merged.
    """
    n_features = V.n_features
    relative, bounds, min_prob = V.relative, V.bounds, V.min_prob
    out_v, out_p, out_len = S.out_v, S.out_p, S.out_len
    states = S.states
    probs = S.probs
    cur = 0
    n_cur = 1
    states[0, 0, :] = 0.0
    probs[0, 0] = 1.0
    fv, fp = S.feat_v, S.feat_p
    for i in range(n_features):
        k = 0
        for c in range(out_len[i]):
            value = out_v[i, c] + (x[i] if relative else 0.0)
            value = min(max(value, bounds[i]), bounds[n_features + i])
            merged = False
            for q in range(k):
                if fv[q] == value:
                    fp[q] += out_p[i, c]
                    merged = True
                    break
            if not merged:
                fv[k], fp[k] = value, out_p[i, c]
                k += 1
        best = 0.0
        kept = 0
        for r in range(n_cur):
            for c in range(k):
                joint = probs[cur, r] * fp[c]
                best = max(best, joint)
                if joint >= min_prob:
                    kept += 1
        if k == 1 and kept == n_cur:  # one next value, every branch stays: in place
            for r in range(n_cur):
                states[cur, r, i] = fv[0]
                probs[cur, r] = probs[cur, r] * fp[0]
            continue
        size = max(kept, 1)
        if size > states.shape[1]:  # more branches than the scratch holds
            grown_s = np.empty((2, size, n_features))
            grown_p = np.empty((2, size))
            grown_s[cur, :n_cur] = states[cur, :n_cur]
            grown_p[cur, :n_cur] = probs[cur, :n_cur]
            states, probs = grown_s, grown_p
        nxt = 1 - cur
        idx = 0
        for r in range(n_cur):
            for c in range(k):
                joint = probs[cur, r] * fp[c]
                if (joint >= min_prob or (kept == 0 and joint == best)) and idx < size:
                    states[nxt, idx, :] = states[cur, r, :]
                    states[nxt, idx, i] = fv[c]
                    probs[nxt, idx] = joint
                    idx += 1
        cur = nxt
        n_cur = idx
    total = 0.0
    for r in range(n_cur):
        total += probs[cur, r]
    out_p = np.empty(n_cur)
    for r in range(n_cur):
        out_p[r] = probs[cur, r] / total
    return states[cur, :n_cur].copy(), out_p


@numba.njit(nogil=True, cache=True)
def query_packed(P, x, scratch=None):  # noqa: N803  # pragma: no cover (compiled)
    """Return ``(next_states, probs, reward, terminal, confidence)`` for inputs ``x``.

    ``P`` is a :class:`PackedModel` of a model with at least one reward example.
    ``scratch`` (from :func:`new_scratch`) saves allocating the work space on every call;
    one scratch serves one caller at a time, and one that no longer fits the model (a
    later pack with more outcomes per leaf) is replaced by a fresh one for the call. The
    returned arrays are new.
    """
    if P.views is None:
        V = unpack(P.ints, P.floats)  # noqa: N806
    else:
        V = P.views  # noqa: N806
    if scratch is None:
        work = _scratch_for(V, _CALL_ROWS)
    elif _fits(scratch, V):
        work = scratch
    else:
        work = _scratch_for(V, _CALL_ROWS)
    return _query(V, work, x)


@numba.njit(nogil=True, cache=True)
def query_state(ints, floats, state, action, history):  # pragma: no cover (compiled)
    """Build the inputs of ``(state, history, action)`` and answer as :func:`query_packed`.

    ``ints`` and ``floats`` are a :class:`PackedModel`'s arrays (from Python, two arrays
    cross into compiled code much faster than the decoded views or a scratch); ``history``
    holds up to k past actions, oldest first. The work space is allocated per call, so
    concurrent callers are safe. Returns ``(status, next_states, probs, reward, terminal,
    confidence)``; status 1 means the state is not finite, 2 that a history action is out
    of range (the other values are then placeholders).
    """
    V = unpack(ints, floats)  # noqa: N806
    n, n_actions = V.n_features, V.num_actions
    x = np.zeros(V.n_inputs)
    for i in range(n):
        if not np.isfinite(state[i]):
            return 1, np.empty((0, n)), np.empty(0), 0.0, 0.0, 0.0
        x[i] = state[i]
    offset = n + (V.history - history.size) * n_actions
    for past in history:
        if not 0 <= past < n_actions:
            return 2, np.empty((0, n)), np.empty(0), 0.0, 0.0, 0.0
        x[offset + past] = 1.0
        offset += n_actions
    x[n + V.history * n_actions + action] = 1.0
    states, probs, reward, terminal, confidence = _query(V, _scratch_for(V, _CALL_ROWS), x)
    return 0, states, probs, reward, terminal, confidence
