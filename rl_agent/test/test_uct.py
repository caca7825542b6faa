import dataclasses
import itertools
import threading
import time

import numpy as np
import pytest

from conftest import taxi_optimal_steps
from rl_agent.models.exploration import ExplorationModel
from rl_agent.models.factored import FactoredModel
from rl_agent.models.model import Model, Prediction
from rl_agent.planners.base import Discretizer
from rl_agent.planners.uct import (
    MIN_VISITS,
    POOL_PER_ROW,
    TABLE_BUDGET,
    UCT,
    _hash,
    _rehash,
    _snap,
)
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


def test_unchanged_generation_asks_nothing_and_a_new_one_is_seen_by_the_next_rollout():
    model = Chain()
    for a in range(2):  # both actions of state 3 reach the goal and pay 10
        model.table[3, a] = dataclasses.replace(model.table[3, a], reward=10.0)
    uct = planner(model, 300)
    root = np.array([3.0])
    uct.best_action(root)
    asked = model.queries
    assert asked == uct.stats.queries == 2
    before = uct.q_values(root)
    assert before.min() > 9.0
    for a in range(2):  # the model changes: state 3 now costs 10
        model.table[3, a] = dataclasses.replace(model.table[3, a], reward=-10.0)
    uct.max_rollouts = 1
    uct.best_action(root)  # same generation: the cached predictions are used
    assert model.queries == asked
    assert (uct.q_values(root) > 9.0).all()
    uct.plan_on_new_model()
    assert uct.stats.generation == 2  # set_model was the first
    uct.best_action(root)  # one rollout of one step, through the changed prediction
    assert model.queries == asked + 1 == uct.stats.queries
    after = uct.q_values(root)
    changed = np.flatnonzero(after != before)
    assert changed.size == 1 and after[changed[0]] < 0.0


def test_lazy_caps_give_the_eager_caps():
    lazy, eager = (planner(Chain(noisy=True), 2000, seed=3) for _ in range(2))
    for uct in (lazy, eager):
        uct.best_action(np.array([0.0]))
        uct.best_action(np.array([1.0]))
    counts = {tuple(n): eager.counts(n) for n in eager.nodes}
    assert max(v for v, _ in counts.values()) > MIN_VISITS * 2
    for uct in (lazy, eager):
        uct.plan_on_new_model()
    for node, (visits, acts) in counts.items():  # reading the counts caps them now
        capped_visits, capped_acts = eager.counts(np.array(node))
        assert capped_visits == min(visits, MIN_VISITS * 2)
        assert capped_acts.tolist() == np.minimum(acts, MIN_VISITS).tolist()
    for uct in (lazy, eager):  # the lazy planner caps each node at its first touch
        uct.best_action(np.array([2.0]))
        uct.plan_on_new_model()
        uct.plan_on_new_model()
        uct.best_action(np.array([0.0]))
    for node in eager.nodes:
        assert lazy.counts(node)[0] == eager.counts(node)[0]
        assert lazy.counts(node)[1].tolist() == eager.counts(node)[1].tolist()
        assert lazy.q_values(node).tolist() == eager.q_values(node).tolist()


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
    # a stub clock that advances 0.25 s per reading: the first rollout "takes" 0.25 s, so
    # the budget of 1 s runs one rollout per chunk and stops after the fourth
    ticks = itertools.count()
    uct = UCT(2, gamma=GAMMA, max_time=1.0, max_rollouts=10**9, seed=0,
              clock=lambda: 0.25 * next(ticks))
    uct.set_model(Chain())
    uct.best_action(np.array([0.0]))
    assert uct.last_rollouts == 4
    ticks = itertools.count()
    uct.max_rollouts = 3  # the rollout cap binds before the clock
    uct.best_action(np.array([0.0]))
    assert uct.last_rollouts == 3
    assert uct.stats.rollouts == 7


def test_an_interrupt_from_another_thread_ends_the_search_after_its_rollout():
    uct = planner(Chain(noisy=True), 10)
    uct.best_action(np.array([0.0]))  # compiles; the predictions are cached
    search = threading.Thread(target=uct.search, args=(np.array([0.0]), (), 10**12),
                              daemon=True)
    search.start()
    time.sleep(0.2)  # the search runs (if the machine lets it: an early interrupt ends it too)
    uct.set_interrupted(True)
    search.join(60)  # without the interrupt: hours
    assert not search.is_alive()
    assert uct.last_rollouts < 10**12
    uct.search(np.array([0.0]), (), 5)  # while interrupted a new search runs none
    assert uct.last_rollouts == 0
    uct.set_interrupted(False)
    uct.search(np.array([0.0]), (), 5)
    assert uct.last_rollouts == 5


def test_stats_count_the_search():
    model = Chain(noisy=True)
    uct = planner(model, 100)
    for s in (0, 1):
        uct.best_action(np.array([float(s)]))
    stats = uct.stats
    assert stats.rollouts == 200
    assert stats.queries == model.queries == 8
    assert stats.hits == stats.steps - stats.queries > 0
    assert stats.value_nodes == stats.prediction_rows == len(uct.nodes) == 4
    assert stats.evictions == 0 and stats.generation == 1


@pytest.mark.parametrize("kind", ["integers", "halves", "random"])
def test_hash_spreads_states_over_the_table(kind):
    """Integer-valued, half-integer and random states: short probes, even home slots."""
    grid = np.array(list(itertools.product(range(16), range(16), range(8), range(8))), float)
    keys = {"integers": grid, "halves": grid / 2 - 3.0,
            "random": np.random.default_rng(0).normal(size=grid.shape)}[kind]
    n = len(keys)  # 16,384 keys in 32,768 slots
    slots = np.full(2 * n, -1, dtype=np.int64)
    _rehash(keys, n, slots)
    mask = slots.size - 1
    home = np.array([_hash(k, k.size) & mask for k in keys])
    where = np.empty(n, dtype=np.int64)
    where[slots[slots >= 0]] = np.flatnonzero(slots >= 0)
    probe = (where - home) & mask
    assert probe.max() < 40 and probe.mean() < 1.0  # ~0.5 expected at half load
    per_block = np.bincount(home // 512, minlength=64)  # 256 expected per block
    assert per_block.min() > 180 and per_block.max() < 340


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
    for x in (0.0, 0.3, 2.99, 5.0, -1.0, 7.0):
        assert _snap(x, d.min_state[0], d.width[0], d.bins[0]) == d.snap(np.array([x]))[0]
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


@pytest.mark.parametrize("k, cap", [(0, 0), (1, 0), (1, 24)])
def test_compiled_and_python_model_paths_agree(k, cap, sweep):
    desc, experiences = sweep
    model = FactoredModel(desc, learner="c45", n_trees=3, history=k, seed=0)
    model.update(experiences[::2])
    root, history = np.array([2.0, 2.0, 1.0, 2.0]), [3] * k
    results = []
    for m in (model, Wrapped(model)):
        uct = UCT(6, gamma=0.9, max_depth=10, max_time=None, max_rollouts=300, history=k,
                  max_nodes=cap, seed=3)
        uct.set_model(m)
        actions = [uct.best_action(root, history) for _ in range(3)]
        results.append((actions, uct.q_values(root, history).tolist(), uct.nodes.tolist(),
                        uct.stats))
    assert results[0] == results[1]
    assert (results[0][3].evictions > 0) == (cap > 0)


@pytest.mark.parametrize("k", [0, 1])
@pytest.mark.parametrize("mode", ["unknown", "unvisitedstates", "unvisitedactions",
                                  "variancenovelty"])
def test_compiled_bonuses_plan_as_the_wrappers_own_queries(mode, k, sweep):
    # the compiled search adds the bonus itself; hidden behind Wrapped, the same wrapper
    # is asked from Python for every prediction: the searches must agree step for step
    desc, experiences = sweep
    kwargs = {"unknown": {"qmax": 50.0}, "variancenovelty": {"n": 3.0, "v": 2.0}}.get(
        mode, {"n": 3.0})
    results, bonuses = [], []
    for hide in (False, True):
        inner = FactoredModel(desc, learner="c45", n_trees=3, history=k, m=10, seed=0)
        model = ExplorationModel(Wrapped(inner) if hide else inner, mode,
                                 min_state=desc.min_state, max_state=desc.max_state, **kwargs)
        model.update(experiences[:400:3])
        root, history = np.array([2.0, 2.0, 1.0, 2.0]), [3] * k
        uct = UCT(6, gamma=0.9, max_depth=10, max_time=None, max_rollouts=300, history=k,
                  seed=3)
        uct.set_model(Wrapped(model) if hide else model)
        actions = [uct.best_action(root, history) for _ in range(3)]
        results.append((actions, uct.q_values(root, history).tolist(), uct.nodes.tolist(),
                        uct.stats))
        bonuses.append(sum(model.query(s, a).reward - inner.query(s, a).reward
                           for s in (e.state for e in experiences[::37]) for a in range(6)))
    assert results[0] == results[1]
    assert results[0][3].queries > 0 and bonuses[0] == bonuses[1] != 0  # bonuses were paid


class Walk(Model):
    """A walk on [0, 10] whose continuous positions make hundreds of nodes.

    Action 0 quits (pays 1, ends). Action 1 steps forward by 0.31, 0.47 or 0.73 (costs
    0.1); once at 3 or beyond it collects 10 and ends. From 0, walking is worth about 5.
    """

    def __init__(self):
        self.queries = 0

    def update(self, experiences):
        return False

    def query(self, state, action, history=()):
        self.queries += 1
        here = state[None, :].copy()
        if action == 0:
            return Prediction(here, np.ones(1), 1.0, 1.0, 1.0, True)
        if state[0] >= 3.0:
            return Prediction(here, np.ones(1), 10.0, 1.0, 1.0, True)
        steps = state[0] + np.array([[0.31], [0.47], [0.73]])
        return Prediction(steps, np.array([0.3, 0.4, 0.3]), -0.1, 0.0, 1.0, True)

    def copy(self):
        return self


def walker(cap, seed=0, rollouts=3000):
    uct = UCT(2, gamma=0.9, max_depth=20, max_time=None, max_rollouts=rollouts,
              max_nodes=cap, seed=seed)
    uct.set_model(Walk())
    return uct


class WideWalk(Walk):
    """Walk whose moves have 100 outcomes each (as forests of continuous outputs give)."""

    def query(self, state, action, history=()):
        if action == 0 or state[0] >= 3.0:
            return super().query(state, action, history)
        self.queries += 1
        steps = state[0] + np.linspace(0.3, 0.8, 100)[:, None]
        return Prediction(steps, np.full(100, 0.01), -0.1, 0.0, 1.0, True)


def test_predictions_of_many_outcomes_keep_the_pool_within_its_cap():
    # 100 outcomes per prediction against a budget of 8 per row: one eviction of half the
    # rows is not enough room, and the pool used to double past its cap at every call
    uct = UCT(2, gamma=0.9, max_depth=20, max_time=None, max_rollouts=3000, max_nodes=64,
              seed=0)
    uct.set_model(WideWalk())
    for root in (0.0, 0.2, 1.0, 0.0):
        uct.best_action(np.array([root]))
        assert uct._preds.pool_p.size <= 8 * 64
    assert uct.stats.evictions > 0


def test_node_cap_bounds_the_tables_and_keeps_the_recent_nodes():
    free = walker(0)
    roots = [np.array([x]) for x in (0.0, 0.2, 1.0)]
    for root in roots:
        free.best_action(root)
    assert free.stats.value_nodes > 200 and free.stats.evictions == 0
    uct = walker(64)
    for root in roots:
        uct.best_action(root)
        uct.best_action(root)
        stats = uct.stats
        assert stats.evictions > 0
        assert stats.value_nodes <= 64 and stats.prediction_rows <= 64
        assert uct._values.keys.shape[0] == uct._preds.keys.shape[0] == 64
        # the root, used by every rollout, survived every eviction: all 6000 visits counted
        assert uct.counts(root)[0] == 1 + 6000
    # the outcome pool stayed within its cap, and compaction kept every cached prediction
    preds, walk = uct._preds, Walk()
    assert preds.pool_p.size <= 8 * 64
    cached = 0
    for row in range(uct.stats.prediction_rows):
        for action in np.flatnonzero(preds.off[row] >= 0):
            start, size = preds.off[row, action], preds.size[row, action]
            truth = walk.query(preds.keys[row], action)
            assert preds.pool_s[start : start + size].tolist() == truth.next_states.tolist()
            assert preds.pool_p[start : start + size].tolist() == truth.probs.tolist()
            assert preds.reward[row, action] == truth.reward
            cached += 1
    assert cached > 32
    with pytest.raises(ValueError, match="max_nodes"):
        walker(43)


@pytest.mark.parametrize("k, delayed", [(0, False), (2, False), (2, True)])
def test_default_cap_fills_the_table_budget(k, delayed):
    """The default cap is the largest power of 2 whose full tables fit TABLE_BUDGET."""
    uct = UCT(7, history=k, delayed=delayed, seed=0)
    uct.set_model(Chain())
    uct._allocate(4)  # car-sized states: 4 features, 7 actions
    tables = (uct._values, uct._preds._replace(pool_s=np.zeros((0, 4)), pool_p=np.zeros(0)))
    per_row = sum(a.nbytes for t in tables for a in t) / uct._values.keys.shape[0]
    per_row += POOL_PER_ROW * 8 * (4 + 1)  # the pool's outcome states and probabilities
    cap = uct.max_nodes
    assert cap & (cap - 1) == 0
    assert cap * per_row <= TABLE_BUDGET < 2 * cap * per_row


def test_tiny_cap_still_finds_the_optimal_action():
    for seed in range(3):
        uct = walker(128, seed)  # under the 212 nodes that the search holds uncapped
        actions = [uct.best_action(np.array([x])) for x in (0.0, 0.2, 1.0)]
        assert actions == [1, 1, 1]
        assert uct.stats.evictions > 0


def test_same_seed_same_actions_with_evictions():
    runs = []
    for _ in range(2):
        uct = walker(64, seed=5, rollouts=500)
        actions = [uct.best_action(np.array([x])) for x in (0.0, 0.5, 1.3, 2.0)]
        runs.append((actions, uct.stats, uct.nodes.tolist()))
    assert runs[0] == runs[1]
    assert runs[0][1].evictions > 0
