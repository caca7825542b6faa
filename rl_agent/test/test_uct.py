import time

import numpy as np
import pytest

from conftest import taxi_optimal_steps
from rl_agent.models.factored import FactoredModel
from rl_agent.models.model import Model, Prediction
from rl_agent.planners.base import Discretizer
from rl_agent.planners.uct import MIN_VISITS, UCT, _make_key
from rl_env.envs.taxi import Taxi

GAMMA = 0.9


class Chain(Model):
    """A 5-state chain towards a goal (state 4); no path ever goes back.

    Action 1 steps to s + 1 (reward 0); action 0 jumps to s + 2 (reward -4). Reaching
    the goal pays 10 and ends the episode. Noisy: a step falls (ends the episode, no reward)
    with probability 0.2, and a jump lands at s + 1 with probability 0.3.
    """

    def __init__(self, noisy=False):
        self.queries = 0
        self.table = {}
        for s in range(4):
            for a in range(2):
                moves = {s + 1: 1.0} if a == 1 else ({s + 1: 0.3, s + 2: 0.7} if noisy else
                                                     {s + 2: 1.0})
                fall = 0.2 if noisy and a == 1 else 0.0
                goal = (1 - fall) * sum(q for t, q in moves.items() if t >= 4)
                on = {float(t): q for t, q in moves.items() if t < 4}
                if not on:  # every outcome ends the episode: the next state is irrelevant
                    on = {float(s): 1.0}
                total = sum(on.values())
                self.table[s, a] = Prediction(
                    np.array([[t] for t in on]), np.array(list(on.values())) / total,
                    10 * goal + (-4.0 if a == 0 else 0.0), fall + goal, 1.0, True)

    def update(self, experiences):
        return False

    def query(self, state, action, history=()):
        self.queries += 1
        return self.table[int(state[0]), action]

    def copy(self):
        return self


def chain_q(model):
    """Q* of the chain by value iteration over its table."""
    q = np.zeros((4, 2))
    for _ in range(100):
        v = q.max(axis=1)
        for (s, a), p in model.table.items():
            nxt = v[p.next_states[:, 0].astype(int)] @ p.probs
            q[s, a] = p.reward + GAMMA * (1 - p.terminal) * nxt
    return q


def planner(model, rollouts, **kw):
    # reward_range stays 1 (the chain's is 14): exploration then fades within 20000 rollouts
    kw.setdefault("gamma", GAMMA)
    uct = UCT(2, max_time=None, max_rollouts=rollouts, seed=kw.pop("seed", 0), **kw)
    uct.set_model(model)
    return uct


@pytest.mark.parametrize("noisy", [False, True])
def test_root_q_converges_to_value_iteration(noisy):
    q_star = chain_q(Chain(noisy))
    errors = {}
    for rollouts in (200, 20000):
        uct = planner(Chain(noisy), rollouts)
        action = uct.best_action(np.array([0.0]))
        assert action == 1
        errors[rollouts] = np.abs(uct.q_values(np.array([0.0])) - q_star[0]).max()
    assert errors[20000] < 0.05
    assert errors[20000] < errors[200] / 5


def test_best_action_optimal_in_every_chain_state():
    uct = planner(Chain(noisy=True), 3000)
    for s in range(4):
        assert uct.best_action(np.array([float(s)])) == 1


def test_predictions_cached_per_node_and_refreshed_after_model_change():
    model = Chain()
    uct = planner(model, 500)
    uct.best_action(np.array([0.0]))
    assert model.queries == 8  # 4 non-terminal states x 2 actions, asked once each
    uct.best_action(np.array([1.0]))
    assert model.queries == 8
    uct.plan_on_new_model()
    uct.best_action(np.array([0.0]))
    assert model.queries == 16


def test_visit_caps_after_plan_on_new_model():
    uct = planner(Chain(), 2000)
    uct.best_action(np.array([0.0]))
    visits, acts = uct.counts(np.array([0.0]))
    assert visits > MIN_VISITS * 2 and acts.max() > MIN_VISITS
    uct.plan_on_new_model()
    visits, acts = uct.counts(np.array([0.0]))
    assert visits == MIN_VISITS * 2 and acts.max() == MIN_VISITS


def test_same_seed_same_actions_and_values():
    runs = []
    for _ in range(2):
        uct = planner(Chain(noisy=True), 300, seed=7)
        actions = [uct.best_action(np.array([float(s)])) for s in (0, 2, 1, 3)]
        runs.append((actions, uct.q_values(np.array([0.0])).tolist()))
    assert runs[0] == runs[1]
    other = planner(Chain(noisy=True), 300, seed=8)
    other.best_action(np.array([0.0]))
    assert other.q_values(np.array([0.0])).tolist() != runs[0][1]


def test_rollout_cap_and_time_budget_respected():
    uct = planner(Chain(), 50)
    uct.best_action(np.array([0.0]))
    assert uct.last_rollouts == 50
    uct = UCT(2, gamma=GAMMA, max_time=0.05, max_rollouts=10**9, seed=0)
    uct.set_model(Chain())
    uct.best_action(np.array([0.0]))  # compiles if needed
    start = time.perf_counter()
    uct.best_action(np.array([0.0]))
    assert time.perf_counter() - start < 0.1
    assert 0 < uct.last_rollouts < 10**9


def test_history_nodes_hold_past_actions():
    uct = UCT(2, gamma=GAMMA, max_time=None, max_rollouts=200, history=2, delayed=True, seed=0)
    uct.set_model(Chain())
    uct.best_action(np.array([0.0]), history=[1])
    nodes = {tuple(n) for n in uct.nodes}
    assert len(next(iter(nodes))) == 3
    # the root (one past action, one missing), then a step and a jump from it
    assert {(0.0, -1.0, 1.0), (1.0, 1.0, 1.0), (2.0, 1.0, 0.0)} <= nodes
    assert uct.q_values(np.array([2.0]), history=[1, 0]) is not None
    assert uct.q_values(np.array([0.0]), history=[]) is None


def test_plain_uct_asks_with_the_history_but_shares_values():
    class Recording(Chain):
        def query(self, state, action, history=()):
            self.asked = getattr(self, "asked", set()) | {(int(state[0]), tuple(history))}
            return super().query(state, action, history)

    model = Recording()
    uct = UCT(2, gamma=GAMMA, max_time=None, max_rollouts=200, history=2, seed=0)
    uct.set_model(model)
    uct.best_action(np.array([0.0]), history=[1])
    assert {tuple(n) for n in uct.nodes} == {(0.0,), (1.0,), (2.0,), (3.0,)}
    # the model is asked with each path's own last two actions
    assert {(0, (1,)), (1, (1, 1)), (2, (1, 0)), (2, (1, 1))} <= model.asked
    assert uct.q_values(np.array([2.0]), [0, 0]) == pytest.approx(uct.q_values(np.array([2.0])))


class Drift(Model):
    """A line [0, 5]: action 1 moves by +0.7 and pays 1, action 0 moves by -0.7."""

    def __init__(self):
        self.asked = set()

    def update(self, experiences):
        return False

    def query(self, state, action):
        self.asked.add(float(state[0]))
        move = 0.7 if action == 1 else -0.7
        return Prediction(state[None, :] + move, np.ones(1), float(action), 0.0, 1.0, True)

    def copy(self):
        return self


def test_continuous_state_tracked_inside_bins():
    d = Discretizer(np.array([0.0]), np.array([5.0]), 5)
    key = np.empty(1)
    for x in (0.0, 0.3, 2.99, 5.0):
        _make_key(np.array([x]), np.zeros(0), d.min_state, d.width, d.bins.astype(float), key)
        assert key[0] == d.snap(np.array([x]))[0]
    model = Drift()
    uct = UCT(2, gamma=GAMMA, max_time=None, max_rollouts=300, discretizer=d, seed=0)
    uct.set_model(model)
    assert uct.best_action(np.array([0.2])) == 1
    grid = {0.0, 1.0, 2.0, 3.0, 4.0, 5.0}
    assert len(model.asked) >= 4 and model.asked <= grid  # only asked at grid points
    assert set(uct.nodes[:, 0].tolist()) <= grid


@pytest.fixture(scope="module")
def taxi_model(sweep):
    desc, experiences = sweep
    model = FactoredModel(desc, learner="c45", n_trees=1, seed=0)
    model.update(experiences)
    return model


def test_taxi_delivers_in_optimal_steps(taxi_model):
    # gamma 0.9 and reward_range 1 (c = 20): with the release's 0.99 and 30 (c = 6000) the
    # rollouts are near-uniform random walks that need far more than 2000 per step
    for start in [(2, 3, 4, 2), (3, 2, 2, 1), (3, 1, 1, 3), (0, 0, 1, 3)]:
        env = Taxi(stochastic=False, seed=0)
        env.ns, env.ew, env.passenger, env.destination = start
        uct = UCT(6, gamma=0.9, max_depth=50, max_time=None, max_rollouts=2000, seed=1)
        uct.set_model(taxi_model)
        steps = 0
        while not env.terminal() and steps < 50:
            env.apply(uct.best_action(env.sensation()))
            steps += 1
        assert steps == taxi_optimal_steps(start)


class Wrapped(Model):
    """Hides a model's type, so that the planner asks it from Python."""

    def __init__(self, model):
        self.model = model

    def update(self, experiences):
        return self.model.update(experiences)

    def query(self, state, action, history=()):
        return self.model.query(state, action, history)

    def copy(self):
        return Wrapped(self.model.copy())


@pytest.mark.parametrize("k", [0, 1])
def test_compiled_and_python_model_paths_agree(k, sweep):
    desc, experiences = sweep
    model = FactoredModel(desc, learner="c45", n_trees=3, history=k, seed=0)
    model.update(experiences[::2])
    root, history = np.array([2.0, 2.0, 1.0, 2.0]), [3] * k
    results = []
    for m in (model, Wrapped(model)):
        uct = UCT(6, gamma=0.9, max_time=None, max_rollouts=300, history=k, seed=3)
        uct.set_model(m)
        actions = [uct.best_action(root, history) for _ in range(3)]
        results.append((actions, uct.q_values(root, history).tolist(), uct.nodes.tolist()))
    assert results[0] == results[1]
