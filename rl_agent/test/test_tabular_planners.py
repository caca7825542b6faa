"""Value iteration, policy iteration and prioritized sweeping on hand-built models, on a learned
Taxi model, and within their budgets; the shared tests run once per planner."""

import itertools

import numpy as np
import pytest

from conftest import taxi_optimal_steps
from rl_agent.models.exploration import ExplorationModel
from rl_agent.models.factored import FactoredModel
from rl_agent.models.model import Model, Prediction
from rl_agent.models.rmax import RMaxModel
from rl_agent.planners import tabular
from rl_agent.planners.base import Discretizer
from rl_agent.planners.policy_iteration import PolicyIteration
from rl_agent.planners.sweeping import PrioritizedSweeping
from rl_agent.planners.value_iteration import ValueIteration
from rl_common import Experience
from rl_env.envs.taxi import Taxi

# Tolerance on values per planner: sweeping stops propagating small changes.
TOLS = {ValueIteration: 1e-3, PolicyIteration: 1e-3, PrioritizedSweeping: 0.02}


@pytest.fixture(params=list(TOLS), ids=lambda cls: cls.__name__)
def planner_cls(request):
    return request.param


@pytest.fixture
def tol(planner_cls):
    return TOLS[planner_cls]


class FunctionModel(Model):
    """A deterministic model given by ``step(state, action) -> (next, reward, terminal)``."""

    def __init__(self, step):
        self.step = step
        self.queries = 0

    def update(self, experiences):
        return False

    def query(self, state, action):
        self.queries += 1
        nxt, reward, terminal = self.step(np.asarray(state, dtype=float), action)
        return Prediction(
            np.atleast_2d(np.asarray(nxt, dtype=float)),
            np.ones(1),
            float(reward),
            float(terminal),
            1.0,
            True,
        )

    def copy(self):
        return FunctionModel(self.step)


def chain_step(state, action, length=5, goal_reward=1.0):
    """Actions 0 left, 1 right; stepping right onto the last state pays and ends."""
    x = state[0] + (1 if action == 1 else -1)
    x = min(max(x, 0), length - 1)
    if x == length - 1:
        return [x], goal_reward, 1.0
    return [x], 0.0, 0.0


def grid_step(state, action):
    """3x3 grid, actions N S E W, -1 a step, (2, 2) the terminal goal; off-grid leaves it."""
    dr, dc = [(-1, 0), (1, 0), (0, 1), (0, -1)][action]
    r, c = state[0] + dr, state[1] + dc
    return [r, c], -1.0, float((r, c) == (2, 2))


def cycle_step(state, action):
    return state, 1.0, 0.0


def ring_step(state, action):
    """A ring of 1000 states paying 1 a step: values never converge with gamma = 1."""
    return [(state[0] + 1) % 1000], 1.0, 0.0


def make(planner_cls, model, n_actions, **kwargs):
    planner = planner_cls(n_actions, seed=0, **kwargs)
    planner.set_model(model)
    return planner


def test_chain_policy_and_values(planner_cls, tol):
    gamma = 0.9
    planner = make(planner_cls, FunctionModel(chain_step), 2, gamma=gamma)
    for x in range(4):
        assert planner.best_action(np.array([x])) == 1
    for x in range(4):
        q = planner.q_values(np.array([x]))
        assert q[1] == pytest.approx(gamma ** (3 - x), abs=tol)
        assert q[0] == pytest.approx(gamma * gamma ** (3 - max(x - 1, 0)), abs=tol)
    assert planner.last_plan.converged


def test_grid_policy_and_values(planner_cls, tol):
    gamma = 0.95
    planner = make(
        planner_cls,
        FunctionModel(grid_step),
        4,
        gamma=gamma,
        min_state=np.zeros(2),
        max_state=np.full(2, 2.0),
    )
    for r in range(3):
        for c in range(3):
            if (r, c) == (2, 2):
                continue
            state = np.array([r, c], dtype=float)
            a = planner.best_action(state)
            assert a in ([1] if r < 2 else []) + ([2] if c < 2 else [])
            d = 4 - r - c
            v = -sum(gamma**k for k in range(d))
            assert planner.q_values(state).max() == pytest.approx(v, abs=tol)
    # Off-grid next states self-loop rather than join the table.
    assert planner.num_states == 8


def test_terminal_probability_weights_the_future(planner_cls, tol):
    model = FunctionModel(lambda s, a: (s, 1.0, 0.5))
    planner = make(planner_cls, model, 1, gamma=0.9)
    planner.best_action(np.zeros(1))
    assert planner.q_values(np.zeros(1))[0] == pytest.approx(1 / (1 - 0.45), abs=tol)


@pytest.fixture
def rmax_taxi(sweep):
    model = RMaxModel(6, n_features=4, m=1)
    model.update(sweep[1])
    return model


@pytest.fixture
def factored_taxi(sweep):
    desc, experiences = sweep
    model = FactoredModel(desc, learner="c45", n_trees=1, seed=0)
    model.update(experiences)
    return model


def assert_optimal_on_taxi(planner):
    planner.plan_on_new_model()
    for seed in range(6):
        env = Taxi(stochastic=False, seed=seed)
        best = taxi_optimal_steps((env.ns, env.ew, env.passenger, env.destination))
        steps = 0
        while not env.terminal() and steps < 100:
            env.apply(planner.best_action(env.sensation()))
            steps += 1
        assert steps == best


def test_taxi_policy_is_optimal_on_a_learned_model(planner_cls, rmax_taxi):
    assert_optimal_on_taxi(make(planner_cls, rmax_taxi, 6, gamma=0.99))


def test_value_iteration_taxi_policy_is_optimal_on_a_learned_factored_model(factored_taxi):
    assert_optimal_on_taxi(make(ValueIteration, factored_taxi, 6, gamma=0.99))


class FakeTime:
    """Stands in for the ``time`` module: each reading of the clock advances it 10 ms."""

    def __init__(self):
        self.readings = itertools.count()

    def perf_counter(self):
        return 0.01 * next(self.readings)


def test_non_converging_values_stop_at_the_time_cap(planner_cls, monkeypatch):
    planner = make(planner_cls, FunctionModel(cycle_step), 2, gamma=1.0, max_time=0.2)
    clock = FakeTime()
    monkeypatch.setattr(tabular, "time", clock)
    planner.best_action(np.zeros(1))
    assert not planner.last_plan.converged
    assert 0 < planner.last_plan.loops < 500000
    # The budget is checked between batches of growing size: 20 readings (0.2 s) and a few.
    assert 0.2 <= planner.last_plan.seconds < 0.3
    assert next(clock.readings) < 30


def test_value_iteration_loop_cap():
    planner = make(ValueIteration, FunctionModel(cycle_step), 2, gamma=1.0, max_loops=7)
    planner.best_action(np.zeros(1))
    assert planner.last_plan.loops == 7
    # In-place sweeps: each of the two actions adds 1 to the best value so far.
    assert planner.q_values(np.zeros(1)).max() == pytest.approx(14.0, abs=0.01)


def test_policy_iteration_loop_cap():
    planner = make(PolicyIteration, FunctionModel(cycle_step), 2, gamma=1.0, max_loops=7)
    planner.best_action(np.zeros(1))
    assert planner.last_plan.loops == 7
    # Each improvement step: 10 evaluation sweeps and the improvement add 1 each (the
    # first improvement, switching action, adds one more).
    assert planner.q_values(np.zeros(1)).max() == pytest.approx(7 * 11 + 1, abs=0.01)


def test_policy_iteration_evaluation_sweeps_per_improvement():
    planner = make(
        PolicyIteration, FunctionModel(cycle_step), 1, gamma=1.0, max_loops=3, eval_sweeps=2
    )
    planner.best_action(np.zeros(1))
    assert planner.q_values(np.zeros(1))[0] == pytest.approx(3 * 3, abs=0.01)


def test_sweeping_update_cap():
    planner = make(PrioritizedSweeping, FunctionModel(cycle_step), 2, gamma=1.0, max_updates=7)
    planner.best_action(np.zeros(1))
    assert planner.last_plan.loops == 7
    # Each backup adds 1 to the best value so far.
    assert planner.q_values(np.zeros(1)).max() == pytest.approx(7.0, abs=0.01)


def test_sweeping_small_changes_are_not_propagated():
    planner = make(PrioritizedSweeping, FunctionModel(chain_step), 2, gamma=0.9, threshold=10.0)
    planner.best_action(np.zeros(1))
    # One full sweep only: state 0 still has its initial values behind it.
    assert planner.last_plan.loops == 2 * 4
    assert planner.q_values(np.zeros(1)).max() < 0.1


def test_continuous_states_plan_on_bins(planner_cls, tol):
    def step(state, action):
        x = state[0] + (1.0 if action == 1 else -1.0)
        return [x], float(x >= 4), float(x >= 4)

    planner = make(
        planner_cls,
        FunctionModel(step),
        2,
        gamma=0.9,
        discretizer=Discretizer(np.zeros(1), np.full(1, 5.0), 5),
    )
    assert planner.best_action(np.array([0.3])) == 1
    assert planner.best_action(np.array([2.9])) == 1
    # Grid points 0-3 only: the move off the left edge self-loops, the goal ends the episode.
    assert planner.num_states == 4
    # 0.99 snaps to the grid point 1: three moves right reach the goal at 4
    assert planner.q_values(np.array([0.99]))[1] == pytest.approx(0.9**2, abs=tol)


def test_far_states_self_loop(planner_cls):
    model = FunctionModel(lambda s, a: chain_step(s, a, length=150))
    planner = make(planner_cls, model, 2, gamma=0.99)
    planner.best_action(np.zeros(1))
    # States 0-100 are in the table; the goal, 149 steps away, is beyond the horizon.
    assert planner.num_states == 101
    assert planner.q_values(np.zeros(1)).max() < 0.01


def test_cache_is_refreshed_only_on_a_new_model(planner_cls, tol):
    reward = {"goal": 1.0}
    model = FunctionModel(lambda s, a: chain_step(s, a, goal_reward=reward["goal"]))
    planner = make(planner_cls, model, 2, gamma=0.9)
    planner.best_action(np.zeros(1))
    queries = model.queries
    planner.best_action(np.zeros(1))
    assert model.queries == queries
    reward["goal"] = -1.0
    planner.plan_on_new_model()
    assert model.queries > queries
    assert planner.q_values(np.array([3.0]))[1] == pytest.approx(-1.0, abs=tol)
    assert planner.best_action(np.array([3.0])) == 0


def test_observed_states_join_the_table(planner_cls, tol):
    planner = make(planner_cls, FunctionModel(chain_step), 2, gamma=0.9)
    planner.observe(Experience([2.0], 1, 0.0, [3.0], False))
    planner.plan_on_new_model()
    assert planner.q_values(np.array([2.0]))[1] == pytest.approx(0.9, abs=tol)
    assert planner.q_values(np.array([0.0])) is not None


def test_same_seed_same_choices(planner_cls):
    def run():
        planner = make(planner_cls, FunctionModel(lambda s, a: (s, 0.0, 0.0)), 3, gamma=0.9)
        return [planner.best_action(np.array([float(i)])) for i in range(20)]

    assert run() == run()


def withheld_taxi(sweep):
    """Return the Taxi sweep split in two: the experiences of five states, and the others."""
    withheld = {(0.0, 0.0, 0.0, 1.0), (0.0, 4.0, 1.0, 2.0), (4.0, 0.0, 2.0, 3.0),
                (2.0, 2.0, 4.0, 0.0), (4.0, 3.0, 3.0, 0.0)}
    late = [e for e in sweep[1] if tuple(e.state.tolist()) in withheld]
    early = [e for e in sweep[1] if tuple(e.state.tolist()) not in withheld]
    assert len(late) == 6 * len(withheld)
    return early, late


class CountingRMax(RMaxModel):
    """R-MAX counts that count the queries asked of them."""

    queries = 0

    def query(self, state, action):
        self.queries += 1
        return super().query(state, action)


def plan_from_start(planner, model, experiences):
    planner.set_model(model)
    for e in experiences:
        planner.observe(e)
    planner.plan_on_new_model()


@pytest.mark.parametrize("explore", [False, True], ids=["greedy", "unknown"])
def test_replanning_after_a_model_change_is_incremental(planner_cls, tol, sweep, explore):
    """After new experiences, the warm re-plan asks only for the changed states, ends at
    the values of a plan from scratch and backs up fewer (state, action) pairs."""
    desc, _ = sweep
    early, late = withheld_taxi(sweep)

    def model():
        counts = CountingRMax(6, n_features=4, m=1)
        if not explore:
            return counts, counts
        return counts, ExplorationModel(
            counts, "unknown", min_state=desc.min_state, max_state=desc.max_state, qmax=20.0
        )

    counts, warm_model = model()
    counts.update(early)
    warm = make(planner_cls, warm_model, 6, gamma=0.95)
    plan_from_start(warm, warm_model, early)
    assert warm.last_plan.converged
    before = warm.q.copy()
    queries = counts.queries
    warm_model.update(late)
    for e in late:
        warm.observe(e)
    warm.plan_on_new_model()
    assert counts.queries - queries == 6 * 5  # the five states of the new experiences
    assert warm.last_plan.converged

    cold_counts, cold_model = model()
    cold_counts.update(early + late)
    cold = make(planner_cls, cold_model, 6, gamma=0.95)
    plan_from_start(cold, cold_model, early + late)
    assert cold.last_plan.converged
    assert warm.num_states == cold.num_states
    for key in cold._keys:
        assert warm.q_values(np.array(key)) == pytest.approx(
            cold.q_values(np.array(key)), abs=tol
        )
    assert np.abs(warm.q - before).max() > 10 * tol  # the new experiences changed values
    assert warm.last_plan.updates < cold.last_plan.updates


def test_replanning_without_a_change_backs_up_nothing(planner_cls):
    reward = {"goal": 1.0}
    model = FunctionModel(lambda s, a: chain_step(s, a, goal_reward=reward["goal"]))
    planner = make(planner_cls, model, 2, gamma=0.9)
    planner.best_action(np.zeros(1))
    first = planner.last_plan.updates
    planner.plan_on_new_model()  # a model that may generalise: every state is asked again
    assert planner.last_plan.updates == 0 and planner.last_plan.converged
    reward["goal"] = 2.0
    planner.plan_on_new_model()
    assert 0 < planner.last_plan.updates < first


def test_only_models_that_change_where_trained_are_replanned_locally():
    desc = Taxi().description
    counts = RMaxModel(6, n_features=4)
    bounds = {"min_state": desc.min_state, "max_state": desc.max_state}
    assert tabular.changes_where_trained(counts)
    assert tabular.changes_where_trained(ExplorationModel(counts, "unknown", qmax=1.0, **bounds))
    assert tabular.changes_where_trained(
        ExplorationModel(counts, "unvisitedstates", n=1.0, **bounds)
    )
    assert not tabular.changes_where_trained(
        ExplorationModel(counts, "variancenovelty", n=1.0, **bounds)
    )
    assert not tabular.changes_where_trained(FactoredModel(desc, learner="c45", seed=0))
    assert not tabular.changes_where_trained(FunctionModel(chain_step))


def test_a_far_state_made_real_is_planned_through(planner_cls, tol):
    model = FunctionModel(lambda s, a: chain_step(s, a, length=150))
    warm = make(planner_cls, model, 2, gamma=0.99)
    warm.best_action(np.zeros(1))
    assert warm.q_values(np.zeros(1)).max() < 0.01  # the goal is beyond the horizon
    warm.best_action(np.array([100.0]))  # state 100 was a far self-loop; now it is real
    assert warm.num_states == 149
    cold = make(planner_cls, FunctionModel(model.step), 2, gamma=0.99)
    cold.observe(Experience([0.0], 1, 0.0, [100.0], False))
    cold.plan_on_new_model()
    for x in (0.0, 50.0, 100.0, 148.0):
        assert warm.q_values(np.array([x])) == pytest.approx(
            cold.q_values(np.array([x])), abs=tol
        )
    assert warm.q_values(np.zeros(1))[1] == pytest.approx(0.99**148, abs=tol)
