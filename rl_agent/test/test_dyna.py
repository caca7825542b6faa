import numpy as np
import pytest

from conftest import CHAIN, chain_episode, greedy_chain
from rl_agent.agents.dyna import Dyna
from rl_agent.agents.qlearner import QLearner
from rl_common import EnvDescription, Experience

A, B = (0.0,), (1.0,)


def episodes_to_learn(agent, limit=300):
    """Return the real episodes until the greedy policy is right and Q(s, right) is 90% right."""
    for episode in range(1, limit + 1):
        chain_episode(agent)
        near = all(agent.q.row((float(s),))[1] >= 0.9 * 0.99 ** (3 - s) for s in range(4))
        if near and greedy_chain(agent) == [1, 1, 1, 1]:
            return episode
    return limit


def test_defaults_match_the_original():
    agent = Dyna(CHAIN)
    assert (agent.alpha, agent.gamma, agent.epsilon, agent.initialvalue) == (0.3, 0.99, 0.1, 0.0)
    assert agent.k == 1000


def test_learns_chain_in_fewer_real_episodes_than_q_learning():
    dyna = [episodes_to_learn(Dyna(CHAIN, k=200, seed=s)) for s in range(3)]
    qlearning = [episodes_to_learn(QLearner(CHAIN, seed=s)) for s in range(3)]
    assert max(dyna) <= 2
    assert min(qlearning) >= 5 * max(dyna)


def test_planning_uses_expected_model_update():
    agent = Dyna(CHAIN, alpha=1.0, gamma=0.5, epsilon=0.0, k=1, seed=0)
    agent.q.row(B)[:] = [4.0, 2.0]
    agent.seed_with(
        [
            Experience(np.array(A), 0, 1.0, np.array(B), False),
            Experience(np.array(A), 0, 1.0, np.array(B), False),
            Experience(np.array(A), 0, 4.0, np.array(B), True),
        ]
    )
    assert agent.q.row(A)[0] == 4.0  # the last, terminal seed: Q = r
    agent.plan()  # one pair tried: (A, 0); mean reward 2, P(B) = 2/3, P(end) = 1/3
    assert agent.q.row(A)[0] == pytest.approx(2.0 + 0.5 * (2 / 3) * 4.0)


def test_no_planning_before_any_experience():
    agent = Dyna(CHAIN, k=5, seed=0)
    agent.plan()
    assert len(agent.q) == 0


def test_same_seed_same_actions():
    def actions(seed):
        agent = Dyna(CHAIN, epsilon=0.3, k=20, seed=seed)
        return [chain_episode(agent) for _ in range(20)]

    assert actions(3) == actions(3)
    assert actions(3) != actions(4)


def test_save_load_round_trip_keeps_the_model(tmp_path):
    agent = Dyna(CHAIN, k=20, seed=1)
    for _ in range(5):
        chain_episode(agent)
    agent.save(tmp_path / "dyna.npz")
    other = Dyna(CHAIN, k=20, seed=1)
    other.load(tmp_path / "dyna.npz")
    assert {k: other.q.row(k).tolist() for k in other.q} == {
        k: agent.q.row(k).tolist() for k in agent.q
    }
    saved, loaded = agent._extra(), other._extra()
    assert saved.keys() == loaded.keys()
    assert all(np.array_equal(saved[name], loaded[name]) for name in saved)
    agent.rng, other.rng = np.random.default_rng(0), np.random.default_rng(0)
    agent.plan()
    other.plan()
    assert {k: other.q.row(k).tolist() for k in other.q} == {
        k: agent.q.row(k).tolist() for k in agent.q
    }


def test_load_q_only_file_and_malformed_model(tmp_path):
    learner = QLearner(CHAIN, seed=0)
    chain_episode(learner)
    learner.save(tmp_path / "q.npz")
    agent = Dyna(CHAIN, seed=0)
    agent.load(tmp_path / "q.npz")
    assert agent.pairs_tried == 0 and len(agent.q) == len(learner.q)

    chain_episode(agent)
    agent.save(tmp_path / "d.npz")
    with np.load(tmp_path / "d.npz", allow_pickle=False) as archive:
        arrays = dict(archive)
    arrays["extra_model_counts"] = arrays["extra_model_counts"] + 1
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ValueError, match="malformed Dyna model.*add up"):
        Dyna(CHAIN).load(tmp_path / "bad.npz")


def test_model_grows_and_round_trips(tmp_path):
    line = EnvDescription(3, [0.0], [200.0], 1.0, 2.0, True, True, "line")
    agent = Dyna(line, k=50, seed=0)
    rng = np.random.default_rng(1)
    experiences = [
        Experience([float(s)], int(a), float(r), [float(n)], bool(t))
        for s, a, r, n, t in zip(
            rng.integers(100, size=500), rng.integers(3, size=500), rng.normal(size=500),
            rng.integers(200, size=500), rng.random(500) < 0.1, strict=True,
        )
    ]
    agent.seed_with(experiences)
    assert agent.pairs_tried == len({(e.state[0], e.action) for e in experiences}) > 64
    saved = agent._extra()
    assert saved["model_counts"].sum() == 500
    assert saved["model_terminal"].sum() == sum(e.terminal for e in experiences)
    assert saved["model_next_counts"].sum() == sum(not e.terminal for e in experiences)
    agent.save(tmp_path / "dyna.npz")
    other = Dyna(line, k=50, seed=0)
    other.load(tmp_path / "dyna.npz")
    loaded = other._extra()
    assert all(np.array_equal(saved[name], loaded[name]) for name in saved)
    agent.rng, other.rng = np.random.default_rng(0), np.random.default_rng(0)
    agent.plan()
    other.plan()
    assert np.array_equal(agent.q.to_arrays(1)[1], other.q.to_arrays(1)[1])
