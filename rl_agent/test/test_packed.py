"""The compiled query over packed forests equals the forests' own Python predictions."""

import numpy as np
import pytest

from rl_agent.models.factored import FactoredModel
from rl_agent.models.packed import PackedModel, new_scratch, pack, query_packed
from rl_common import EnvDescription, Experience


def clip_reward(model, reward):
    desc = model.description
    return float(np.clip(reward, desc.min_reward, desc.max_reward))


def within_bounds(model, i, values, p):
    """Clip feature i's next values to its range and merge equal ones (first order kept)."""
    desc = model.description
    values = np.clip(values, desc.min_state[i], desc.max_state[i])
    uniq, first, inverse = np.unique(values, return_index=True, return_inverse=True)
    order = np.argsort(first)
    return uniq[order], np.bincount(inverse, weights=p)[order]


def reference(model, x):
    """Combine the forests' Python predictions the way the packed query must."""
    n = model.n_features
    reward_v, reward_p = model.reward_forest.predict(x)
    conf = model.reward_forest.confidence(x)
    terminal = 0.0
    if model.terminal_forest is None:
        conf += 1.0
    else:
        tv, tp = model.terminal_forest.predict(x)
        terminal = float(np.clip(tv, 0, 1) @ tp)
        conf += model.terminal_forest.confidence(x)
    if model.feature_forests[0].n_examples == 0:
        return (
            x[None, :n],
            np.ones(1),
            clip_reward(model, reward_v @ reward_p),
            terminal,
            conf / (n + 2),
        )
    states, probs = np.zeros((1, 0)), np.ones(1)
    for i, forest in enumerate(model.feature_forests):
        values, p = forest.predict(x)
        conf += forest.confidence(x)
        if model.relative:
            values = values + x[i]
        values, p = within_bounds(model, i, values, p)
        joint = probs[:, None] * p[None, :]
        keep = joint >= model.min_prob
        if not keep.any():
            keep = joint == joint.max()
        rows, cols = np.nonzero(keep)
        states = np.column_stack([states[rows], values[cols]])
        probs = joint[rows, cols]
    return (
        states,
        probs / probs.sum(),
        clip_reward(model, reward_v @ reward_p),
        terminal,
        conf / (n + 2),
    )


def noisy_grid(episodic, n=300, seed=0):
    desc = EnvDescription(3, [0.0, 0.0], [9.0, 9.0], 0.0, 2.0, episodic, True, "grid")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        s = rng.integers(0, 10, 2).astype(float)
        a = int(rng.integers(3))
        nxt = np.clip(s + [a - 1 + (rng.random() < 0.2), rng.integers(-1, 2)], 0, 9)
        out.append(Experience(s, a, float(-1 - (nxt[0] > 7)), nxt, bool(episodic and nxt[0] == 9)))
    return desc, out


@pytest.mark.parametrize(
    "learner,n_trees,combination,episodic",
    [
        ("c45", 5, "average", True),
        ("c45", 5, "best", True),
        ("c45", 5, "weighted", False),
        ("c45", 3, "separate", True),
        ("c45", 1, "average", True),
        ("m5", 5, "average", True),
        ("m5", 1, "average", False),
        ("stump", 3, "average", True),
    ],
)
def test_packed_query_equals_reference(learner, n_trees, combination, episodic):
    desc, exps = noisy_grid(episodic)
    model = FactoredModel(desc, learner=learner, n_trees=n_trees, combination=combination, seed=1)
    model.update(exps)
    packed = pack(model)
    rng = np.random.default_rng(2)
    for _ in range(100):
        x = model.inputs(rng.integers(0, 10, 2).astype(float), int(rng.integers(3)))
        got = query_packed(packed, x)
        want = reference(model, x)
        assert got[0].shape == want[0].shape
        assert np.allclose(got[0], want[0]) and np.allclose(got[1], want[1])
        assert np.allclose(got[2:], want[2:])


def test_next_states_stay_within_the_feature_ranges():
    desc, exps = noisy_grid(True)
    # in the middle of the grid "action 2" always moves +1: near the border it must not
    # predict a step past 9
    model = FactoredModel(desc, n_trees=5, combination="average", seed=0)
    model.update([e for e in exps if e.state[0] < 7])
    for cell in ([9.0, 9.0], [8.0, 9.0], [0.0, 0.0]):
        for action in range(3):
            prediction = model.query(np.array(cell), action)
            assert (prediction.next_states >= 0).all() and (prediction.next_states <= 9).all()
            assert len({tuple(s) for s in prediction.next_states}) == len(prediction.probs)


def test_query_uses_the_latest_pack():
    desc, exps = noisy_grid(True)
    model = FactoredModel(desc, n_trees=1, seed=0)
    model.update(exps[:10])
    s = exps[0].state
    model.query(s, 0)
    model.update([Experience(s, 0, 7.0, s, True)] * 20)
    assert model.query(s, 0).terminal > 0.5


def walk3(n=400, seed=3):
    """Three features, each moving by -1, 0 or +1 at random: up to 27 next states."""
    desc = EnvDescription(2, [0.0] * 3, [9.0] * 3, 0.0, 1.0, False, True, "walk")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        s = rng.integers(1, 9, 3).astype(float)
        out.append(Experience(s, int(rng.integers(2)), 0.0, s + rng.integers(-1, 2, 3), False))
    return desc, out


def same(a, b):
    return all(np.array_equal(x, y) for x, y in zip(a[:2], b[:2], strict=True)) and a[2:] == b[2:]


def test_many_branches_equal_reference():
    desc, exps = walk3()
    model = FactoredModel(desc, n_trees=5, min_prob=1e-6, seed=4)
    model.update(exps)
    packed = pack(model)
    sizes = []
    for s in [e.state for e in exps[:30]]:
        x = model.inputs(s, 0)
        got, want = query_packed(packed, x), reference(model, x)
        sizes.append(len(got[1]))
        assert np.allclose(got[0], want[0]) and np.allclose(got[1], want[1])
    assert max(sizes) > 16  # more than a query's own work space holds at first


def test_scratch_and_undecoded_packs_answer_the_same():
    desc, exps = noisy_grid(True)
    model = FactoredModel(desc, n_trees=5, seed=1)
    model.update(exps)
    packed = model.packed
    bare = PackedModel(packed.ints, packed.floats)  # decoded at every query
    tiny = FactoredModel(desc, n_trees=5, seed=1)
    tiny.update(exps[:1])
    too_small = new_scratch(tiny.packed)  # one outcome per leaf: does not fit
    scratch = new_scratch(packed)
    rng = np.random.default_rng(5)
    for _ in range(50):
        state, action = rng.integers(0, 10, 2).astype(float), int(rng.integers(3))
        x = model.inputs(state, action)
        want = query_packed(packed, x)
        for got in (query_packed(bare, x), query_packed(packed, x, scratch),
                    query_packed(packed, x, too_small)):
            assert same(got, want)
        public = model.query(state, action)
        assert same((public.next_states, public.probs, public.reward, public.terminal,
                     public.confidence), want)
