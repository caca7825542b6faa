import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rl_agent.models.exploration import MODES, ExplorationModel
from rl_agent.models.model import Change, Model, Prediction
from rl_agent.models.rmax import RMaxModel
from rl_common import Experience

# feature 1 is constant (zero range): it never adds to the novelty distance
LO, HI = [0.0, 0.0, 0.0], [4.0, 0.0, 10.0]
A, B, C = [0.0, 0.0, 0.0], [1.0, 0.0, 5.0], [4.0, 0.0, 10.0]
UNKNOWN_R = -0.001


def exp(state, action, reward=1.0, next_state=None, terminal=False):
    nxt = state if next_state is None else next_state
    return Experience(np.array(state), action, reward, np.array(nxt), terminal)


def wrap(mode, m=2, **kwargs):
    return ExplorationModel(
        RMaxModel(2, n_features=3, m=m), mode, min_state=LO, max_state=HI, **kwargs
    )


class FixedModel(Model):
    """Predicts the same known outcome, with confidence 0.8, everywhere."""

    def update(self, experiences):
        return Change.NONE

    def query(self, state, action):
        return Prediction(np.array([state]), np.ones(1), 2.0, 0.25, 0.8, True)

    def copy(self):
        return self


def test_unknown_mode_uses_qmax_and_terminates():
    model = wrap("unknown", qmax=50.0)
    pred = model.query(A, 0)
    assert (pred.reward, pred.terminal, pred.known, pred.confidence) == (50.0, 1.0, False, 0.0)
    assert model.update([exp(A, 0, 3.0, B)])
    pred = model.query(A, 0)
    assert (pred.reward, pred.terminal, pred.confidence) == (50.0, 1.0, 0.25)
    assert model.update([exp(A, 0, 1.0, C, True)])
    pred = model.query(A, 0)
    assert pred.known and pred.reward == 2.0 and pred.terminal == 0.5
    assert pred.next_states.tolist() == [B]
    assert not model.update([exp(A, 0, 9.0, C)])  # known and frozen


@pytest.mark.parametrize("mode", ["greedy", "epsilongreedy"])
def test_greedy_modes_pass_predictions_through(mode):
    model = wrap(mode, m=1)
    pred = model.query(B, 1)
    assert (pred.reward, pred.terminal, pred.confidence, pred.known) == (UNKNOWN_R, 0, 0, False)
    assert model.update([exp(B, 1, 7.0, C)])
    # the wrapped model's (cached) prediction itself comes back
    assert model.query(B, 1) is model.model.query(B, 1)
    assert model.query(B, 1).reward == 7.0
    assert not model.update([exp(B, 1, 7.0, C)])


def test_unvisited_states_bonus():
    model = wrap("unvisitedstates", m=1, n=0.5)
    assert model.query(A, 0).reward == pytest.approx(UNKNOWN_R + 0.5)
    assert model.update([exp(A, 0, 2.0)])
    assert model.query(A, 0).reward == 2.0  # known, visited: no bonus
    assert model.query(A, 1).reward == UNKNOWN_R  # the state is visited whatever the action
    assert model.query(B, 0).reward == pytest.approx(UNKNOWN_R + 0.5)
    assert not model.update([exp(A, 0, 2.0)])  # nothing new
    assert model.update([exp(A, 1, 2.0)])  # the wrapped model learns the other action


def test_unvisited_actions_bonus():
    model = wrap("unvisitedactions", m=3, n=0.5)
    assert model.update([exp(A, 0)])
    assert model.query(A, 0).reward == UNKNOWN_R
    assert model.query(A, 1).reward == pytest.approx(UNKNOWN_R + 0.5)
    assert model.query(B, 0).reward == pytest.approx(UNKNOWN_R + 0.5)


def test_variance_novelty_bonus():
    model = wrap("variancenovelty", n=2.0, v=3.0)
    # no visit with action 0 yet: novelty 1, confidence 0
    assert model.query(B, 0).reward == pytest.approx(UNKNOWN_R + 2.0 + 3.0)
    model.update([exp(A, 0), exp(C, 0)])
    # |1-0|/4 + |5-0|/10 = 0.75 to A, 0.75 + 0.5 = 1.25 to C; 0.75 / 3 features = 0.25
    assert model.novelty(B, 0) == pytest.approx(0.25)
    assert model.query(B, 0).reward == pytest.approx(UNKNOWN_R + 2.0 * 0.25 + 3.0)
    # visited pair: novelty 0; one of M=2 visits: confidence 0.25
    assert model.query(A, 0).reward == pytest.approx(UNKNOWN_R + 3.0 * 0.75)
    # never taken action 1: novelty 1
    assert model.query(B, 1).reward == pytest.approx(UNKNOWN_R + 2.0 + 3.0)
    # far outside the ranges: the distance is capped at 1
    assert model.novelty([40.0, 0.0, 0.0], 0) == 1.0
    # the zero-range feature is ignored, never divided by
    assert model.novelty([0.0, 7.0, 0.0], 0) == 0.0
    model.update([exp(A, 0, 1.0)])
    known = model.query(A, 0)
    assert known.known and known.reward == pytest.approx(1.0 + 3.0 * 0.5)


def test_changes_of_predictions_and_bonuses():
    unknown = wrap("unknown", m=2, qmax=50.0)
    assert unknown.update([exp(A, 0)]) == Change.CONFIDENCE  # still unknown: reward qmax
    assert unknown.update([exp(A, 0)]) == Change.ALL  # known now
    variance = wrap("variancenovelty", m=3, v=3.0)
    variance.update([exp(A, 0)])
    assert variance.update([exp(A, 0)]) == Change.ALL  # the confidence moves the v bonus
    actions = wrap("unvisitedactions", m=3, n=0.5)
    assert actions.update([exp(A, 0)]) == Change.ALL  # a newly visited pair: bonus gone
    assert actions.update([exp(A, 0)]) == Change.CONFIDENCE  # visited: only the count
    states = wrap("unvisitedstates", m=1, n=0.5)
    states.update([exp(A, 0)])
    assert states.update([exp(A, 0)]) == Change.NONE  # known, visited, frozen


def test_bonus_added_once_and_inner_prediction_untouched():
    model = wrap("variancenovelty", n=2.0, v=3.0)
    model.update([exp(A, 0), exp(A, 0)])
    inner = model.model.query(A, 0)
    first, second = model.query(A, 0), model.query(A, 0)
    assert first.reward == second.reward == pytest.approx(1.0 + 1.5)
    assert model.model.query(A, 0).reward == inner.reward == 1.0


def test_confidence_is_the_wrapped_models_float():
    model = ExplorationModel(FixedModel(), "variancenovelty", min_state=LO, max_state=HI, v=10.0)
    pred = model.query(A, 0)
    assert pred.confidence == 0.8 and type(pred.confidence) is float
    assert pred.reward == pytest.approx(2.0 + 10.0 * 0.2)
    assert pred.terminal == 0.25


def test_copy_is_independent():
    model = wrap("variancenovelty", n=2.0, v=3.0)
    model.update([exp(A, 0)])
    twin = model.copy()
    twin.update([exp(B, 0), exp(A, 0)])
    assert twin.novelty(B, 0) == 0.0 and twin.query(A, 0).known
    assert model.novelty(B, 0) == pytest.approx(0.25)
    assert not model.query(A, 0).known and model.model.visits(A, 0) == 1


def test_invalid_mode_lists_valid_modes():
    with pytest.raises(ValueError, match="valid modes: unknown, greedy, epsilongreedy") as info:
        wrap("optimistic")
    assert all(mode in str(info.value) for mode in MODES)


@pytest.mark.parametrize(
    ("mode", "kwargs", "message"),
    [
        ("unknown", {}, "needs a finite qmax"),
        ("unknown", {"qmax": float("inf")}, "needs a finite qmax"),
        ("greedy", {"n": 1.0}, "n=1.0 has no effect in mode 'greedy'"),
        ("unvisitedstates", {"v": 1.0}, "v=1.0 has no effect"),
        ("variancenovelty", {"n": -1.0}, "n must be finite and >= 0"),
        ("variancenovelty", {"v": float("nan")}, "v must be finite and >= 0"),
    ],
)
def test_incompatible_arguments(mode, kwargs, message):
    with pytest.raises(ValueError, match=message):
        wrap(mode, **kwargs)


def test_invalid_ranges():
    inner = RMaxModel(2, n_features=3)
    with pytest.raises(ValueError, match="exceeds"):
        ExplorationModel(inner, "greedy", min_state=HI, max_state=LO)
    with pytest.raises(ValueError, match="equally long"):
        ExplorationModel(inner, "greedy", min_state=[0.0], max_state=HI)


def test_invalid_states():
    model = wrap("variancenovelty", n=1.0)
    with pytest.raises(ValueError, match="3 features"):
        model.query([0.0, 0.0], 0)
    with pytest.raises(ValueError, match="finite"):
        model.query([0.0, np.nan, 0.0], 0)
    with pytest.raises(ValueError, match="out of range"):
        model.query(A, 2)
    with pytest.raises(ValueError, match="3 features"):
        model.update([exp(A, 0), exp([0.0, 0.0], 0)])
    with pytest.raises(ValueError, match="out of range"):
        model.update([exp(A, 0), exp(A, 4)])
    # rejected batches neither train the wrapped model nor count as visits
    assert model.model.visits(A, 0) == 0 and model.novelty(A, 0) == 1.0


states = st.lists(st.integers(-1, 5).map(float), min_size=3, max_size=3)
experiences = st.builds(
    exp, states, st.integers(0, 1), st.floats(-1e6, 1e6, allow_nan=False), states, st.booleans()
)


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(st.sampled_from(MODES), st.lists(experiences, max_size=30), states, st.integers(0, 1))
def test_predictions_stay_valid(mode, batch, query_state, action):
    kwargs = {"qmax": 100.0} if mode == "unknown" else {}
    if mode in ("unvisitedstates", "unvisitedactions", "variancenovelty"):
        kwargs["n"] = 1.5
    if mode == "variancenovelty":
        kwargs["v"] = 2.0
    model = wrap(mode, **kwargs)
    model.update(batch)
    for state in [query_state] + [e.state for e in batch]:
        pred = model.query(np.asarray(state), action)
        inner = model.model.query(np.asarray(state), action)
        assert np.all(pred.probs > 0) and pred.probs.sum() == pytest.approx(1.0)
        assert 0.0 <= pred.terminal <= 1.0 and 0.0 <= pred.confidence <= 1.0
        assert np.isfinite(pred.reward)
        assert pred.confidence == inner.confidence and pred.known == inner.known
        if mode != "unknown":
            assert inner.reward <= pred.reward <= inner.reward + 1.5 + 2.0 + 1e-9


def test_unknown_mode_is_optimistic_with_trees_until_they_know():
    from rl_agent.models.factored import FactoredModel
    from rl_common import EnvDescription

    desc = EnvDescription(2, [0.0], [6.0], 10.0, 11.0, True, False, "corridor")
    model = ExplorationModel(FactoredModel(desc, n_trees=1, m=2, seed=0), "unknown",
                             min_state=[0.0], max_state=[6.0], qmax=100.0)
    e = exp([1.0], 1, -1.0, [2.0])
    rewards = []
    for _ in range(2):
        model.update([e])
        rewards.append(model.query(np.array([1.0]), 1).reward)
    assert rewards == [100.0, -1.0]


def test_a_history_goes_to_the_wrapped_model():
    from rl_agent.models.factored import FactoredModel
    from rl_common import EnvDescription

    desc = EnvDescription(2, [0.0], [20.0], 0.0, 1.0, True, False, "delayed")
    inner = FactoredModel(desc, history=1, m=1, seed=0)
    model = ExplorationModel(inner, "unvisitedactions", min_state=[0.0], max_state=[20.0],
                             n=1.0)
    # the effect is that of the previous action (a delay of one step)
    exps = [exp([s], a, 0.0, [s + (1 if h else -1)]) for s in (5.0, 9.0) for a in (0, 1)
            for h in (0, 1)]
    hists = [(h,) for _ in (5.0, 9.0) for _ in (0, 1) for h in (0, 1)]
    assert model.update(exps, hists) & Change.OUTCOMES
    for h, expected in ((0, 8.0), (1, 10.0)):
        ours, theirs = model.query(np.array([9.0]), 0, (h,)), inner.query(np.array([9.0]), 0, (h,))
        assert ours.most_likely().tolist() == [expected] == theirs.most_likely().tolist()
        assert ours.reward == theirs.reward  # a visited pair: no bonus
    assert model.query(np.array([7.0]), 0, (1,)).reward == inner.query(
        np.array([7.0]), 0, (1,)).reward + 1.0  # an unvisited pair
