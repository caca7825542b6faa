import numpy as np
import pytest

from conftest import CHAIN, chain_episode, greedy_chain, taxi_rewards
from rl_agent.agents.qtable import load_qtable
from rl_agent.agents.sarsa import Sarsa
from rl_common import EnvDescription, Experience
from rl_env.envs.taxi import Taxi

A, B, C = (0.0,), (1.0,), (2.0,)


def preset(agent):
    agent.q.row(A)[:] = [1.0, 0.0]
    agent.q.row(B)[:] = [0.0, 2.0]
    agent.q.row(C)[:] = [3.0, 0.0]


def test_defaults_match_the_original():
    agent = Sarsa(CHAIN)
    assert (agent.alpha, agent.gamma, agent.epsilon, agent.lambda_) == (0.3, 0.99, 0.1, 0.1)
    assert agent.initialvalue == 0.0


def test_one_shared_td_error_and_trace_decay():
    agent = Sarsa(CHAIN, alpha=0.5, gamma=0.9, epsilon=0.0, lambda_=0.5, seed=0)
    preset(agent)
    assert agent.first_action(np.array(A)) == 0
    assert agent.next_action(1.0, np.array(B)) == 1
    # delta = 1 + 0.9 * Q(B, 1) - Q(A, 0) = 1.8
    assert agent.q.row(A)[0] == pytest.approx(1.9)
    assert agent.traces == pytest.approx({(A, 0): 0.45, (B, 1): 1.0})
    assert agent.next_action(0.0, np.array(C)) == 0
    # one delta = 0 + 0.9 * 3 - Q(B, 1) = 0.7 for both traced pairs (the original would
    # have used 2.7 - Q(A, 0) = 0.8 for (A, 0))
    assert agent.q.row(B)[1] == pytest.approx(2.0 + 0.5 * 0.7)
    assert agent.q.row(A)[0] == pytest.approx(1.9 + 0.5 * 0.45 * 0.7)
    assert agent.traces == pytest.approx({(A, 0): 0.2025, (B, 1): 0.45, (C, 0): 1.0})
    agent.last_action(2.0)  # delta = 2 - Q(C, 0) = -1
    assert agent.q.row(C)[0] == pytest.approx(2.5)
    assert agent.q.row(B)[1] == pytest.approx(2.35 - 0.5 * 0.45)
    assert agent.q.row(A)[0] == pytest.approx(2.0575 - 0.5 * 0.2025)
    assert agent.traces == {}


def test_traces_are_replacing_and_cleared_each_episode():
    agent = Sarsa(CHAIN, alpha=0.5, gamma=0.9, epsilon=0.0, lambda_=0.5, seed=0)
    preset(agent)
    agent.first_action(np.array(A))
    agent.next_action(0.0, np.array(A))
    assert agent.traces == {(A, 0): 1.0}  # replaced, not 1 + 0.45
    agent.next_action(0.0, np.array(B))
    agent.first_action(np.array(C))  # a new episode without last_action
    assert agent.traces == {(C, 0): 1.0}


def test_traces_below_cutoff_are_dropped():
    agent = Sarsa(CHAIN, epsilon=0.0, lambda_=0.0, seed=0)
    preset(agent)
    agent.first_action(np.array(A))
    agent.next_action(0.0, np.array(B))
    assert agent.traces == {(B, 1): 1.0}


def test_seed_with_expected_sarsa_target():
    agent = Sarsa(CHAIN, alpha=0.5, gamma=0.9, epsilon=0.2, seed=0)
    agent.q.row(B)[:] = [2.0, 4.0]
    agent.seed_with(
        [
            Experience(np.array(A), 1, 1.0, np.array(B), False),
            Experience(np.array(C), 0, 3.0, np.array(B), True),
        ]
    )
    # target = 1 + 0.9 * (0.8 * 4 + 0.2 * 3)
    assert agent.q.row(A)[1] == pytest.approx(0.5 * (1.0 + 0.9 * 3.8))
    assert agent.q.row(C)[0] == pytest.approx(1.5)  # terminal: no bootstrap
    assert agent.traces == {}


def test_learns_chain():
    agent = Sarsa(CHAIN, seed=1)
    for _ in range(200):
        chain_episode(agent)
    assert greedy_chain(agent) == [1, 1, 1, 1]


def test_improves_on_deterministic_taxi():
    totals = taxi_rewards(Sarsa(Taxi(stochastic=False, seed=5).description, seed=2), episodes=400)
    first, last = np.mean(totals[:20]), np.mean(totals[-20:])
    assert last > -50 and last > first + 100


def test_same_seed_same_actions_and_round_trip(tmp_path):
    def run(seed):
        agent = Sarsa(CHAIN, epsilon=0.3, seed=seed)
        return agent, [chain_episode(agent) for _ in range(30)]

    agent, steps = run(4)
    assert steps == run(4)[1] and steps != run(5)[1]
    agent.save(tmp_path / "sarsa.npz")
    other = Sarsa(CHAIN, seed=0)
    other.load(tmp_path / "sarsa.npz")
    assert {k: other.q.row(k).tolist() for k in other.q} == {
        k: agent.q.row(k).tolist() for k in agent.q
    }
    assert other.traces == {}
    _, header, _ = load_qtable(tmp_path / "sarsa.npz")
    assert header["agent"] == "sarsa" and header["options"]["lambda"] == 0.1


def test_invalid_lambda():
    with pytest.raises(ValueError, match="lambda_"):
        Sarsa(CHAIN, lambda_=1.5)


def test_traces_grow_past_their_first_room():
    line = EnvDescription(2, [0.0], [100.0], 1.0, 1.0, True, False, "line")
    agent = Sarsa(line, alpha=0.5, gamma=1.0, epsilon=0.0, lambda_=1.0, seed=0)
    agent.first_action(np.zeros(1))
    for x in range(1, 40):
        agent.next_action(0.0, np.array([float(x)]))
    assert len(agent.traces) == 40 and set(agent.traces.values()) == {1.0}
    agent.last_action(1.0)  # delta = 1 for every traced pair: lambda = gamma = 1
    assert all(agent.q.row((float(x),)).max() == pytest.approx(0.5) for x in range(40))
