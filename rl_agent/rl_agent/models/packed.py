"""A factored model's forests packed into flat arrays, and the compiled query over them.

:meth:`FactoredModel.query` in Python walks 5 trees for every output and combines their
distributions: tens of microseconds. The planner asks the model at every simulated step,
so :func:`pack` concatenates every tree of every forest into one set of arrays after each
update, and :func:`query_packed` answers a query in one compiled call that releases the
GIL. Both give the same predictions (``rl_agent/test/test_packed.py``).

Each output (every feature, the reward, the termination) has ``n_trees`` forest trees plus
an optional full-data tree (the SEPARATE combination). ``weights[o, t]`` is tree t's weight
in output o's prediction (AVERAGE 1/n, WEIGHTED accuracy-based, BEST one-hot, SEPARATE only
the full tree); the forest trees give the confidence.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from rl_agent.models.flat_tree import FlatTree
from rl_agent.models.forest import Combination, Forest

_KL_SCALE = float(np.log(100.0))
_KL_FLOOR = 0.01


#: Order of the integer and the float arrays inside a :class:`PackedModel`.
INT_FIELDS = ("feature", "equal", "left", "right", "leaf", "node_off", "leaf_off", "start",
              "discrete")
FLOAT_FIELDS = ("threshold", "leaf_n", "values", "counts", "coef", "weights", "threshold_out",
                "out_range", "params", "bounds")


class PackedModel(NamedTuple):
    """Every tree of a factored model in two flat arrays (see the module docstring).

    ``ints`` starts with ``len(INT_FIELDS) + 1`` offsets, then holds the integer arrays of
    :data:`INT_FIELDS` one after the other; ``floats`` likewise (offsets stored as floats)
    for :data:`FLOAT_FIELDS`. Two arrays cross into compiled code much faster than
    eighteen. ``params`` is ``[n_features, n_trees, slots, relative, episodic, m, min_prob,
    width, n_inputs, min_reward, max_reward]``; ``coef`` is ``(leaves, n_inputs + 1)`` and
    ``weights`` ``(outputs, slots)``, both flattened; ``bounds`` is the features' minima
    then maxima.
    """

    ints: np.ndarray
    floats: np.ndarray


def _concat(parts: list[np.ndarray], dtype: type) -> np.ndarray:
    offsets = np.cumsum([0] + [p.size for p in parts]) + len(parts) + 1
    return np.concatenate([offsets.astype(dtype)] + [p.ravel().astype(dtype) for p in parts])


def _forest_weights(forest: Forest) -> np.ndarray:
    n = forest.n_trees
    w = np.zeros(n + 1)
    if forest.combination is Combination.SEPARATE:
        w[n] = 1.0
    elif forest.combination is Combination.BEST:
        w[int(np.argmax(forest._hits))] = 1.0  # noqa: SLF001
    elif forest.combination is Combination.WEIGHTED and forest._hits.sum() > 0:  # noqa: SLF001
        w[:n] = forest._hits / forest._hits.sum()  # noqa: SLF001
    else:
        w[:n] = 1.0 / n
    return w


def pack(model) -> PackedModel:  # noqa: ANN001 (a FactoredModel; import cycle)
    """Return the packed arrays of ``model``'s forests (call again after every update)."""
    forests = model.forests
    n_trees = forests[0].n_trees
    slots = n_trees + 1
    empty = FlatTree()
    trees: list[FlatTree] = []
    for forest in forests:
        members = [t.tree for t in forest.trees]
        members.append(forest.full_tree.tree if forest.full_tree is not None else empty)
        trees.extend(members)
    n_inputs = model.n_inputs
    node_off = np.zeros(len(trees), dtype=np.int64)
    leaf_off = np.zeros(len(trees), dtype=np.int64)
    n_nodes = n_leaves = 0
    for i, tree in enumerate(trees):
        node_off[i], leaf_off[i] = n_nodes, n_leaves
        n_nodes += tree.n_nodes
        n_leaves += tree.n_leaves
    start = np.zeros(n_leaves + 1, dtype=np.int64)
    values, counts, coefs = [], [], []
    pos = 0
    for i, tree in enumerate(trees):
        base = leaf_off[i]
        start[base : base + tree.n_leaves] = tree.start[: tree.n_leaves] + pos
        pos += int(tree.start[tree.n_leaves]) if tree.start.size > tree.n_leaves else 0
        values.append(tree.values)
        counts.append(tree.counts)
        coef = np.zeros((tree.n_leaves, n_inputs + 1))
        if tree.coef.shape == (tree.n_leaves, n_inputs + 1):
            coef = tree.coef
        coefs.append(coef)
    start[n_leaves] = pos
    cat = np.concatenate
    ints = {
        "feature": cat([t.feature for t in trees]),
        "equal": cat([t.equal for t in trees]),
        "left": cat([t.left for t in trees]),
        "right": cat([t.right for t in trees]),
        "leaf": cat([t.leaf for t in trees]),
        "node_off": node_off,
        "leaf_off": leaf_off,
        "start": start,
        "discrete": np.array([int(f.discrete) for f in forests]),
    }
    floats = {
        "threshold": cat([t.threshold for t in trees]),
        "leaf_n": cat([t.leaf_n for t in trees]),
        "values": cat(values),
        "counts": cat(counts),
        "coef": cat(coefs),
        "weights": np.array([_forest_weights(f) for f in forests]),
        "threshold_out": np.array([f.merge_threshold for f in forests]),
        "out_range": np.array([f.output_range for f in forests]),
        "params": np.array(
            [
                model.n_features,
                n_trees,
                slots,
                float(model.relative),
                float(model.terminal_forest is not None),
                float(forests[0].m),
                model.min_prob,
                max(1, int(np.diff(start).max(initial=1))),
                n_inputs,
                model.description.min_reward,
                model.description.max_reward,
            ]
        ),
        "bounds": np.concatenate([model.description.min_state, model.description.max_state]),
    }
    return PackedModel(
        _concat([ints[k] for k in INT_FIELDS], np.int64),
        _concat([floats[k] for k in FLOAT_FIELDS], np.float64),
    )


@numba.njit(nogil=True, cache=True)
def _leaf_of(p_feature, p_threshold, p_equal, p_left, p_right, p_leaf, node_off, leaf_off, t, x):
    base = node_off[t]
    node = 0
    while p_feature[base + node] >= 0:
        i = base + node
        value = x[p_feature[i]]
        goes_left = value == p_threshold[i] if p_equal[i] else value <= p_threshold[i]
        node = p_left[i] if goes_left else p_right[i]
    return leaf_off[t] + p_leaf[base + node]


@numba.njit(nogil=True, cache=True)
def query_packed(P, x):  # noqa: N803
    """Return ``(next_states, probs, reward, terminal, confidence)`` for inputs ``x``.

    ``P`` is a :class:`PackedModel` of a model with at least one reward example.
    """
    ints, fl = P.ints, P.floats
    feature = ints[ints[0] : ints[1]]
    equal = ints[ints[1] : ints[2]]
    left = ints[ints[2] : ints[3]]
    right = ints[ints[3] : ints[4]]
    leaf = ints[ints[4] : ints[5]]
    node_off = ints[ints[5] : ints[6]]
    leaf_off = ints[ints[6] : ints[7]]
    start = ints[ints[7] : ints[8]]
    discrete = ints[ints[8] : ints[9]]
    fo = np.empty(11, dtype=np.int64)
    for k in range(11):
        fo[k] = int(fl[k])
    threshold = fl[fo[0] : fo[1]]
    leaf_n = fl[fo[1] : fo[2]]
    values = fl[fo[2] : fo[3]]
    counts = fl[fo[3] : fo[4]]
    params = fl[fo[8] : fo[9]]
    bounds = fl[fo[9] : fo[10]]
    n_in = int(params[8])
    slots = int(params[2])
    coef = fl[fo[4] : fo[5]].reshape((leaf_n.size, n_in + 1))
    weights = fl[fo[5] : fo[6]].reshape((discrete.size, slots))
    threshold_out = fl[fo[6] : fo[7]]
    out_range = fl[fo[7] : fo[8]]
    n_features = int(params[0])
    n_trees = int(params[1])
    relative = params[3] > 0
    episodic = params[4] > 0
    m = params[5]
    min_prob = params[6]
    n_out = weights.shape[0]
    width = int(params[7])
    cap = width * slots
    out_v = np.zeros((n_out, cap))
    out_p = np.zeros((n_out, cap))
    out_len = np.zeros(n_out, dtype=np.int64)
    conf = np.zeros(n_out)
    tv = np.zeros((slots, width))
    tp = np.zeros((slots, width))
    tl = np.zeros(slots, dtype=np.int64)
    for o in range(n_out):
        disc = discrete[o] == 1
        for t in range(slots):
            g = _leaf_of(feature, threshold, equal, left, right, leaf,
                         node_off, leaf_off, o * slots + t, x)
            tl[t] = 0
            if disc:
                total = 0.0
                for j in range(start[g], start[g + 1]):
                    total += counts[j]
                if total > 0:
                    for j in range(start[g], start[g + 1]):
                        tv[t, tl[t]] = values[j]
                        tp[t, tl[t]] = counts[j] / total
                        tl[t] += 1
            elif leaf_n[g] > 0:
                value = coef[g, n_in]
                for j in range(n_in):
                    value += coef[g, j] * x[j]
                tv[t, 0] = value
                tp[t, 0] = 1.0
                tl[t] = 1
        # combined distribution: weighted sum, outcomes within the threshold merge
        k = 0
        for t in range(slots):
            w = weights[o, t]
            if w == 0.0:
                continue
            for j in range(tl[t]):
                if tp[t, j] <= 0:
                    continue
                merged = False
                for q in range(k):
                    if out_v[o, q] == tv[t, j] or abs(out_v[o, q] - tv[t, j]) < threshold_out[o]:
                        out_p[o, q] += tp[t, j] * w
                        merged = True
                        break
                if not merged:
                    out_v[o, k] = tv[t, j]
                    out_p[o, k] = tp[t, j] * w
                    k += 1
        if k > 0:
            s = 0.0
            for q in range(k):
                s += out_p[o, q]
            for q in range(k):
                out_p[o, q] /= s
        out_len[o] = k
        # confidence from the forest trees (not the full-data tree)
        if n_trees == 1:
            g = _leaf_of(feature, threshold, equal, left, right, leaf,
                         node_off, leaf_off, o * slots, x)
            conf[o] = min(1.0, leaf_n[g] / (2.0 * m)) if tl[0] > 0 else 0.0
        elif disc:
            kl = 0.0
            for a in range(n_trees):
                for b in range(n_trees):
                    if a == b:
                        continue
                    for j in range(tl[a]):
                        if tp[a, j] <= 0:
                            continue
                        q = 0.0
                        found = False
                        for jj in range(tl[b]):
                            if tv[b, jj] == tv[a, j]:
                                q += tp[b, jj]
                                found = True
                        if not found or q < _KL_FLOOR:
                            q = _KL_FLOOR
                        kl += tp[a, j] * np.log(tp[a, j] / q)
            c = 1.0 - kl / (n_trees * (n_trees - 1)) / _KL_SCALE
            conf[o] = min(1.0, max(0.0, c))
        else:
            mean = 0.0
            means = np.zeros(n_trees)
            for a in range(n_trees):
                for j in range(tl[a]):
                    means[a] += tv[a, j] * tp[a, j]
                mean += means[a]
            mean /= n_trees
            var = 0.0
            for a in range(n_trees):
                var += (means[a] - mean) ** 2
            sd = np.sqrt(var / (n_trees - 1))
            conf[o] = min(1.0, max(0.0, 1.0 - sd / out_range[o]))
    reward = 0.0
    for q in range(out_len[n_features]):
        reward += out_v[n_features, q] * out_p[n_features, q]
    # a linear leaf can extrapolate past what the domain can pay: keep to its range
    reward = min(max(reward, params[9]), params[10])
    terminal = 0.0
    confidence = conf[n_features]
    if episodic:
        for q in range(out_len[n_features + 1]):
            terminal += min(1.0, max(0.0, out_v[n_features + 1, q])) * out_p[n_features + 1, q]
        confidence += conf[n_features + 1]
    else:
        confidence += 1.0
    if out_len[0] == 0:
        states = np.empty((1, n_features))
        states[0, :] = x[:n_features]
        probs = np.ones(1)
    else:
        for i in range(n_features):
            confidence += conf[i]
        states = np.zeros((1, n_features))
        probs = np.ones(1)
        fv = np.empty(out_v.shape[1])
        fp = np.empty(out_v.shape[1])
        for i in range(n_features):
            # the feature's next values, kept within its range (a tree's change can point
            # past a wall or a bound), equal values merged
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
            n_cur = probs.size
            best = 0.0
            kept = 0
            for r in range(n_cur):
                for c in range(k):
                    joint = probs[r] * fp[c]
                    best = max(best, joint)
                    if joint >= min_prob:
                        kept += 1
            new_states = np.empty((max(kept, 1), n_features))
            new_probs = np.empty(max(kept, 1))
            idx = 0
            for r in range(n_cur):
                for c in range(k):
                    joint = probs[r] * fp[c]
                    if joint >= min_prob or (kept == 0 and joint == best):
                        if idx < new_probs.size:
                            new_states[idx, :] = states[r, :]
                            new_states[idx, i] = fv[c]
                            new_probs[idx] = joint
                            idx += 1
            states = new_states[:idx]
            probs = new_probs[:idx]
        total = probs.sum()
        probs = probs / total
    confidence = min(1.0, max(0.0, confidence / (n_features + 2)))
    return states, probs, reward, terminal, confidence
