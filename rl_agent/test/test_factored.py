import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rl_agent.models.factored import FactoredModel
from rl_agent.models.model import Change
from rl_agent.models.packed import pack
from rl_common import EnvDescription, Experience


def test_single_tree_learns_deterministic_taxi_exactly(sweep):
    desc, experiences = sweep
    model = FactoredModel(desc, learner="c45", n_trees=1, m=1, seed=0)
    model.update(experiences)
    for e in experiences:
        p = model.query(e.state, e.action)
        assert p.known and p.reward == e.reward and p.terminal == float(e.terminal)
        if not e.terminal:
            assert p.probs.tolist() == [1.0] and p.next_states[0].tolist() == e.next_state.tolist()


def test_forest_predicts_deterministic_taxi(sweep):
    desc, experiences = sweep
    model = FactoredModel(desc, learner="c45", n_trees=5, seed=1)
    model.update(experiences)
    right = [
        np.array_equal(model.query(e.state, e.action).most_likely(), e.next_state)
        for e in experiences if not e.terminal
    ]
    assert np.mean(right) > 0.99
    confidences = [model.query(e.state, e.action).confidence for e in experiences[:200]]
    assert min(confidences) >= 0.0 and max(confidences) <= 1.0 and np.mean(confidences) > 0.8


DESC = EnvDescription(2, [0.0, 0.0], [10.0, 10.0], 0.0, 1.0, True, False, "line")


def line_experiences(n=60):
    # action 1 moves feature 0 by +1 (capped at 10), action 0 by -1; feature 1 constant
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        s = np.array([float(rng.integers(0, 11)), float(rng.integers(0, 11))])
        a = int(rng.integers(2))
        nxt = s.copy()
        nxt[0] = min(10.0, max(0.0, s[0] + (1 if a else -1)))
        out.append(Experience(s, a, -1.0, nxt, False))
    return out


def test_unknown_before_data():
    p = FactoredModel(DESC, seed=0).query(np.array([3.0, 4.0]), 1)
    assert not p.known and p.reward == -0.001 and p.next_states.tolist() == [[3.0, 4.0]]
    assert p.confidence == 0.0 and p.terminal == 0.0


@pytest.mark.parametrize("relative", [True, False])
def test_relative_and_absolute_transitions(relative):
    model = FactoredModel(DESC, n_trees=1, relative=relative, seed=0)
    model.update(line_experiences(400))
    p = model.query(np.array([4.0, 7.0]), 1)
    assert p.next_states[np.argmax(p.probs)].tolist() == [5.0, 7.0]
    assert p.reward == -1.0
    if relative:  # the change generalises to states never seen with this value
        x = model.inputs(np.array([4.0, 7.0]), 1)
        assert model.feature_forests[0].predict(x)[0].tolist() == [1.0]


def test_history_inputs():
    model = FactoredModel(DESC, history=2, seed=0)
    x = model.inputs(np.array([1.0, 2.0]), 1, [0, 1])
    assert x.tolist() == [1, 2, 1, 0, 0, 1, 0, 1]
    assert model.inputs(np.array([1.0, 2.0]), 0, [1]).tolist() == [1, 2, 0, 0, 0, 1, 1, 0]
    assert model.inputs(np.array([1.0, 2.0]), 0).tolist()[2:6] == [0, 0, 0, 0]
    with pytest.raises(ValueError, match="k is 2"):
        model.inputs(np.array([1.0, 2.0]), 0, [0, 0, 0])


def test_delayed_effect_is_learnt_through_history():
    # the action taken two steps ago moves the feature; the current action does nothing
    model = FactoredModel(EnvDescription(2, [0.0], [20.0], 0.0, 1.0, True, False), history=2,
                          n_trees=1, seed=0)
    rng = np.random.default_rng(1)
    exps, hists = [], []
    for _ in range(300):
        s = float(rng.integers(2, 18))
        hist = [int(rng.integers(2)), int(rng.integers(2))]
        a = int(rng.integers(2))
        exps.append(Experience([s], a, 0.0, [s + (1 if hist[0] else -1)], False))
        hists.append(hist)
    model.update(exps, hists)
    assert model.query(np.array([9.0]), 0, [1, 0]).most_likely().tolist() == [10.0]
    assert model.query(np.array([9.0]), 1, [0, 1]).most_likely().tolist() == [8.0]


def test_terminal_transitions_train_only_reward_and_termination():
    model = FactoredModel(DESC, n_trees=1, seed=0)
    model.update([Experience([1.0, 1.0], 0, -0.5, [9.0, 9.0], True)])
    assert model.feature_forests[0].n_examples == 0 and model.reward_forest.n_examples == 1
    p = model.query(np.array([1.0, 1.0]), 0)
    assert not p.known  # no data on next states yet
    assert p.terminal == 1.0 and p.reward == -0.5
    assert p.next_states.tolist() == [[1.0, 1.0]]


def test_reward_kept_to_the_described_range():
    model = FactoredModel(DESC, n_trees=1, seed=0)  # rewards in [-1, 0]
    model.update([Experience([1.0, 1.0], 0, 5.0, [1.0, 1.0], False)])
    assert model.query(np.array([1.0, 1.0]), 0).reward == 0.0


def test_non_episodic_never_terminates():
    desc = EnvDescription(2, [0.0, 0.0], [10.0, 10.0], 0.0, 1.0, False, False, "loop")
    model = FactoredModel(desc, n_trees=1, seed=0)
    model.update(line_experiences(50))
    assert model.terminal_forest is None and model.query(np.array([2.0, 2.0]), 0).terminal == 0.0


def test_generation_counts_reported_changes():
    model = FactoredModel(DESC, n_trees=3, m=1, seed=0)  # (m 1: no small-count changes)
    exps = line_experiences(300)
    assert model.update(exps[:200]) == Change.ALL and model.generation == 1
    assert model.packed.generation == 1
    for e in exps[200:]:  # already predicted: absorbed into pure leaves
        assert model.update([e]) == Change.NONE
    assert model.generation == 1 and model.packed.generation == 1
    s = np.array([4.0, 4.0])
    assert model.update([Experience(s, 1, 0.0, s, False)]) & Change.OUTCOMES  # a surprise
    assert model.generation == 2 and model.packed.generation == 2
    assert model.query(s, 1).reward != -1.0


@pytest.mark.parametrize("learner,combination", [("c45", "average"), ("m5", "weighted"),
                                                 ("stump", "separate")])
def test_repacking_only_replaced_trees_equals_a_fresh_pack(learner, combination):
    model = FactoredModel(DESC, learner=learner, n_trees=3, combination=combination, seed=0)
    kept = 0
    for e in line_experiences(40):
        before = model._packed
        if not model.update([e]):  # no prediction moved: the pack stays
            assert model.packed is before
            kept += 1
            continue
        packed, fresh = model.packed, pack(model, model.generation)
        assert np.array_equal(packed.ints, fresh.ints)
        assert np.array_equal(packed.floats, fresh.floats, equal_nan=True)
    assert kept < 40


def test_min_prob_must_be_a_probability():
    with pytest.raises(ValueError, match="min_prob"):
        FactoredModel(DESC, min_prob=0.0)


def test_copy_is_independent():
    model = FactoredModel(DESC, n_trees=3, seed=0)
    model.update(line_experiences(100))
    s = np.array([4.0, 4.0])
    before = model.query(s, 1)
    clone = model.copy()
    clone.update([Experience(s, 1, 50.0, [0.0, 0.0], True)] * 30)
    after = model.query(s, 1)
    assert after.reward == before.reward and after.terminal == before.terminal
    assert clone.query(s, 1).reward != before.reward


@pytest.mark.parametrize(
    "state,action,match",
    [([1.0], 0, "2 finite numbers"), ([1.0, np.nan], 0, "finite"), ([1.0, 2.0], 2, "action 2")],
)
@pytest.mark.parametrize("trained", [False, True])
def test_bad_queries(state, action, match, trained):
    model = FactoredModel(DESC, seed=0)
    if trained:  # (the compiled path checks the state itself)
        model.update(line_experiences(20))
    with pytest.raises(ValueError, match=match):
        model.query(np.array(state), action)


def test_bad_histories():
    model = FactoredModel(DESC, history=2, m=1, seed=0)
    model.update(line_experiences(20), [(0, 1)] * 20)
    assert model.query(np.array([1.0, 2.0]), 0, [1, 0]).known
    with pytest.raises(ValueError, match="history action 2 is out of range"):
        model.query(np.array([1.0, 2.0]), 0, [2])
    with pytest.raises(ValueError, match="k is 2"):
        model.query(np.array([1.0, 2.0]), 0, [0, 0, 0])


@pytest.fixture(scope="module")
def trained_m5():
    desc = EnvDescription(3, [-5.0, -5.0], [5.0, 5.0], 0.0, 2.0, True, True, "cont")
    rng = np.random.default_rng(3)
    exps = []
    for _ in range(150):
        s = rng.uniform(-5, 5, 2)
        a = int(rng.integers(3))
        nxt = np.clip(s + rng.normal(0, 0.3, 2) + (a - 1) * 0.5, -5, 5)
        exps.append(Experience(s, a, float(-abs(nxt[0])), nxt, bool(abs(nxt[0]) > 4.8)))
    model = FactoredModel(desc, learner="m5", n_trees=5, seed=3)
    model.update(exps)
    return model


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=2, max_size=2),
    st.integers(0, 2),
)
def test_predictions_are_valid_distributions(trained_m5, state, action):
    p = trained_m5.query(np.array(state), action)
    assert p.next_states.shape[1] == 2 and np.isfinite(p.next_states).all()
    assert (p.probs > 0).all() and np.isclose(p.probs.sum(), 1.0)
    assert np.isfinite(p.reward) and 0.0 <= p.terminal <= 1.0 and 0.0 <= p.confidence <= 1.0


@pytest.mark.parametrize("n_trees", [1, 3])
def test_known_after_m_examples_in_every_tree_and_the_flip_is_an_outcome(n_trees):
    model = FactoredModel(DESC, n_trees=n_trees, m=3, seed=0)
    e = Experience([2.0, 2.0], 1, -1.0, [3.0, 2.0], False)
    for forest in model.forests:
        forest.assign_prob = 1.0  # every tree gets every example: leaf counts 1, 2, 3, 4
    changes, known = [], []
    for _ in range(4):
        changes.append(model.update([e]))
        known.append(model.query(e.state, 1).known)
    assert known == [False, False, True, True]
    # the first example, and the flip to known at m; 1 -> 2 (unknown either way) and 3 -> 4
    # (known either way) move no prediction and no known flag
    assert [bool(c & Change.OUTCOMES) for c in changes] == [True, False, True, False]


def test_known_grows_for_exactly_predicted_linear_outputs():
    # a stochastic domain (no target noise): M5 predicts the constant reward -1 exactly
    # after one example, and its leaf counts must still grow for the pair to become known
    desc = EnvDescription(2, [0.0, 0.0], [10.0, 10.0], 0.0, 1.0, True, True, "line")
    model = FactoredModel(desc, learner="m5", n_trees=1, m=4, seed=0)
    e = Experience([2.0, 2.0], 1, -1.0, [3.0, 2.0], False)
    known = []
    for _ in range(4):
        model.update([e])
        known.append(model.query(e.state, 1).known)
    assert known == [False, False, False, True]


def test_each_experience_stored_once():
    model = FactoredModel(DESC, n_trees=5, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        s = rng.integers(0, 9, 2).astype(float)
        model.update([Experience(s, int(rng.integers(2)), 0.0, s + 1, False)])
    assert model.store.size == 200
    trees = [t for f in model.forests for t in f.trees]
    assert all(t.data.store is model.store for t in trees)
    assert all(t.data.nbytes == t.data._ids.nbytes + t.data._y.nbytes for t in trees)
    assert model.nbytes - model.store.nbytes == sum(f.nbytes for f in model.forests)


def test_resolution_makes_close_c45_outputs_one_class():
    rng = np.random.default_rng(1)
    exps = []
    for _ in range(100):
        s = rng.uniform(0, 9, 2)
        exps.append(Experience(s, int(rng.integers(2)), 0.0, s + rng.uniform(0, 0.05, 2), False))
    exact = FactoredModel(DESC, n_trees=1, seed=0)
    coarse = FactoredModel(DESC, n_trees=1, seed=0, resolution=0.01)  # 0.1 of range 10
    exact.update(exps)
    coarse.update(exps)
    changes = np.unique(coarse.feature_forests[0].trees[0].data.y)
    assert changes.size <= 2 < np.unique(exact.feature_forests[0].trees[0].data.y).size
    with pytest.raises(ValueError, match="resolution"):
        FactoredModel(DESC, resolution=-0.1)
