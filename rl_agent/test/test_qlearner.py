import json

import numpy as np
import pytest

from conftest import CHAIN, chain_episode, greedy_chain, taxi_rewards
from rl_agent.agents import qtable
from rl_agent.agents.qlearner import QLearner
from rl_agent.agents.qtable import (
    QTable,
    Uniforms,
    argmax_random,
    epsilon_greedy,
    load_qtable,
    save_qtable,
)
from rl_common import Experience
from rl_env.envs.taxi import Taxi


def test_defaults_match_the_original():
    agent = QLearner(CHAIN)
    assert (agent.alpha, agent.gamma, agent.epsilon, agent.initialvalue) == (0.3, 0.99, 0.1, 0.0)


def test_hand_computed_updates():
    agent = QLearner(CHAIN, alpha=0.5, gamma=0.9, epsilon=0.0, initialvalue=1.0, seed=0)
    agent.q.row((1.0,))[:] = [2.0, 4.0]
    a = agent.first_action(np.array([0.0]))
    agent.next_action(3.0, np.array([1.0]))
    # Q(0, a) = 1 + 0.5 * (3 + 0.9 * 4 - 1)
    assert agent.q.row((0.0,))[a] == pytest.approx(3.8)
    assert agent.q.row((0.0,))[1 - a] == 1.0
    # greedy in state 1 is action 1; terminal: Q += alpha * (r - Q)
    agent.last_action(-2.0)
    assert agent.q.row((1.0,)).tolist() == pytest.approx([2.0, 1.0])


def test_seed_with_uses_terminal_target():
    agent = QLearner(CHAIN, alpha=0.5, gamma=0.9, seed=0)
    agent.q.row((4.0,))[:] = [10.0, 10.0]
    agent.seed_with(
        [
            Experience(np.array([3.0]), 1, 1.0, np.array([4.0]), True),
            Experience(np.array([2.0]), 1, 0.0, np.array([4.0]), False),
        ]
    )
    assert agent.q.row((3.0,))[1] == pytest.approx(0.5)  # no bootstrap from the goal
    assert agent.q.row((2.0,))[1] == pytest.approx(4.5)


def test_learns_chain():
    agent = QLearner(CHAIN, seed=1)
    for _ in range(200):
        chain_episode(agent)
    assert greedy_chain(agent) == [1, 1, 1, 1]


def test_improves_on_deterministic_taxi():
    totals = taxi_rewards(QLearner(Taxi(stochastic=False).description, seed=2))
    first, last = totals[:20].mean(), totals[-20:].mean()
    assert last > -50 and last > first + 100


def test_same_seed_same_actions():
    def actions(seed):
        agent = QLearner(CHAIN, epsilon=0.3, seed=seed)
        return [chain_episode(agent) for _ in range(30)]

    assert actions(7) == actions(7)
    assert actions(7) != actions(8)


def test_random_tie_break():
    rng = np.random.default_rng(0)
    picks = {argmax_random(np.array([1.0, 3.0, 3.0, 0.0, 3.0]), rng) for _ in range(100)}
    assert picks == {1, 2, 4}
    assert argmax_random(np.array([0.0, 2.0]), rng) == 1


def test_epsilon_greedy_from_one_draw():
    q = np.array([[1.0, 3.0, 3.0, 0.0]])
    grid = (np.arange(1000) + 0.5) / 1000  # midpoints: no draw on a boundary
    picks = np.array([epsilon_greedy(q, 0, 0.2, u) for u in grid])
    # u < 0.2: each action for a fifth of that range; otherwise the tied maxima, half each
    explore, exploit = picks[grid < 0.2], picks[grid >= 0.2]
    assert np.bincount(explore, minlength=4).tolist() == [50, 50, 50, 50]
    assert np.bincount(exploit, minlength=4).tolist() == [0, 400, 400, 0]
    assert epsilon_greedy(q, 0, 0.0, 0.999999) == 2
    assert epsilon_greedy(q, 0, 1.0, 0.999999) == 3


def test_uniform_draws_come_from_the_agent_stream():
    draws = Uniforms(np.random.default_rng(5))
    assert [draws.draw() for _ in range(300)] == np.random.default_rng(5).random(512)[
        :300
    ].tolist()


def test_a_state_is_checked_once_when_new_and_not_when_known(monkeypatch):
    checks, check = [], qtable.as_state

    def counting(state, name="state"):
        checks.append(name)
        return check(state, name)

    monkeypatch.setattr(qtable, "as_state", counting)
    agent = QLearner(CHAIN, seed=0)
    agent.first_action(np.array([0.0]))
    agent.next_action(0.0, np.array([1.0]))
    assert len(checks) == 2  # two new states
    agent.next_action(0.0, np.array([0.0]))
    agent.next_action(0.0, [1.0])  # a list is checked, then found
    assert len(checks) == 3 and len(agent.q) == 2
    for bad in (np.array([np.nan]), np.array([0.0, 1.0]), np.zeros((1, 1)), "x"):
        with pytest.raises(ValueError):
            agent.next_action(0.0, bad)
    with pytest.raises(ValueError, match="out of range"):
        agent.seed_with([Experience(np.array([0.0]), 2, 0.0, np.array([1.0]), False)])


def test_save_load_round_trip(tmp_path):
    agent = QLearner(CHAIN, seed=3)
    for _ in range(50):
        chain_episode(agent)
    path = tmp_path / "q.policy"
    agent.save(path)
    assert path.exists()  # no ".npz" appended
    other = QLearner(CHAIN, initialvalue=5.0, seed=9)
    other.load(path)
    assert list(other.q) == list(agent.q)
    for key in agent.q:
        assert other.q.row(key).tolist() == agent.q.row(key).tolist()
    assert greedy_chain(other) == greedy_chain(agent)
    assert other.q.initial_value == 5.0
    _, header, _ = load_qtable(path)
    assert header["agent"] == "qlearner" and header["num_actions"] == 2
    assert header["options"] == {
        "alpha": 0.3,
        "gamma": 0.99,
        "epsilon": 0.1,
        "initialvalue": 0.0,
        "seed": 3,
    }
    with np.load(path, allow_pickle=False) as archive:
        assert sorted(archive.files) == ["header", "q", "states"]


def test_load_errors(tmp_path):
    agent = QLearner(CHAIN, seed=0)
    with pytest.raises(FileNotFoundError, match="no Q-table file"):
        agent.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a policy at all")
    with pytest.raises(ValueError, match="not a Q-table"):
        agent.load(junk)
    table = QTable(3)
    table.row((1.0,))
    wrong = tmp_path / "wrong.npz"
    save_qtable(wrong, table, agent="qlearner", num_features=1, options={})
    with pytest.raises(ValueError, match="has 3 actions, the environment has 2"):
        agent.load(wrong)
    np.savez(tmp_path / "nohead.npz", states=np.zeros((1, 1)), q=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="missing array"):
        agent.load(tmp_path / "nohead.npz")
    np.savez(
        tmp_path / "shape.npz",
        header=np.array(_header(2, 1)),
        states=np.zeros((2, 1)),
        q=np.zeros((1, 2)),
    )
    with pytest.raises(ValueError, match="q must have shape"):
        agent.load(tmp_path / "shape.npz")
    np.savez(
        tmp_path / "obj.npz",
        header=np.array([{"a": 1}], dtype=object),
        states=np.zeros((0, 1)),
        q=np.zeros((0, 2)),
    )
    with pytest.raises(ValueError, match="not a Q-table"):
        agent.load(tmp_path / "obj.npz")


def _header(num_actions, num_features):
    return json.dumps(
        {
            "format": "texplore-qtable",
            "version": 1,
            "agent": "x",
            "num_actions": num_actions,
            "num_features": num_features,
            "options": {},
        }
    )


def test_next_action_before_first_is_an_error():
    with pytest.raises(RuntimeError, match="first_action"):
        QLearner(CHAIN).next_action(0.0, np.array([0.0]))


def test_table_rows_survive_the_array_growing():
    table = QTable(2, initial_value=1.0)
    first = table.row((0.0,))
    first[:] = [3.0, 4.0]
    for x in range(1, 200):
        table.row((float(x),))[0] = float(x)
    assert table.row((0.0,)).tolist() == [3.0, 4.0]
    assert [table.row((float(x),))[0] for x in range(1, 200)] == [float(x) for x in range(1, 200)]
    again = QTable.from_arrays(*table.to_arrays(1), initial_value=1.0)
    assert np.array_equal(again.to_arrays(1)[1], table.to_arrays(1)[1])


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_q_table_needs_a_finite_initial_value(value):
    with pytest.raises(ValueError, match="initialvalue must be finite"):
        QTable(2, value)
