import numpy as np
import pytest

from conftest import CHAIN, chain_episode
from rl_agent.agents.dyna import Dyna
from rl_agent.agents.qlearner import QLearner
from rl_agent.agents.qtable import QTable, save_qtable
from rl_agent.agents.sarsa import Sarsa
from rl_agent.agents.saved_policy import SavedPolicy
from rl_common import EnvDescription
from rl_common.options import option_specs


@pytest.mark.parametrize("cls", [QLearner, Sarsa, Dyna])
def test_acts_greedily_from_any_tabular_agent(tmp_path, cls):
    learner = cls(CHAIN, seed=1)
    for _ in range(100):
        chain_episode(learner)
    path = tmp_path / f"{cls.name}.npz"
    learner.save(path)
    policy = SavedPolicy(CHAIN, filename=str(path), seed=0)
    assert policy.header["agent"] == cls.name
    assert [policy.first_action(np.array([float(s)])) for s in range(4)] == [1, 1, 1, 1]
    assert chain_episode(policy) == 4
    assert policy.next_action(5.0, np.array([2.0])) == 1  # rewards teach it nothing


def test_ties_and_unseen_states_are_random_and_reproducible(tmp_path):
    table = QTable(3)
    table.row((0.0,))[:] = [1.0, 1.0, 0.0]
    path = tmp_path / "ties.npz"
    save_qtable(path, table, agent="qlearner", num_features=1, options={})

    def actions(seed):
        policy = SavedPolicy(
            EnvDescription(3, [0.0], [4.0], 1.0, 1.0, True, False), filename=str(path), seed=seed
        )
        return [policy.first_action(np.array([s])) for s in (0.0, 0.0, 9.0, 9.0) * 20]

    seen = actions(2)
    assert seen == actions(2)
    assert set(seen[0::4] + seen[1::4]) == {0, 1}
    assert set(seen[2::4] + seen[3::4]) == {0, 1, 2}


def test_save_keeps_header_and_values(tmp_path):
    learner = QLearner(CHAIN, seed=2)
    chain_episode(learner)
    learner.save(tmp_path / "a.npz")
    policy = SavedPolicy(CHAIN, filename=str(tmp_path / "a.npz"))
    policy.save(tmp_path / "b.npz")
    again = SavedPolicy(CHAIN, filename=str(tmp_path / "b.npz"))
    assert again.header == policy.header
    assert {k: again.q.row(k).tolist() for k in again.q} == {
        k: learner.q.row(k).tolist() for k in learner.q
    }


def test_missing_or_invalid_file_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="needs a filename"):
        SavedPolicy(CHAIN)
    with pytest.raises(FileNotFoundError, match="no Q-table file"):
        SavedPolicy(CHAIN, filename=str(tmp_path / "nope.npz"))
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(ValueError, match="not a Q-table"):
        SavedPolicy(CHAIN, filename=str(tmp_path / "text.npz"))
    np.savez(
        tmp_path / "json.npz", header=np.array("{"), states=np.zeros((0, 1)), q=np.zeros((0, 2))
    )
    with pytest.raises(ValueError, match="header is not JSON"):
        SavedPolicy(CHAIN, filename=str(tmp_path / "json.npz"))
    learner = QLearner(EnvDescription(2, [0.0, 0.0], [1.0, 1.0], 1.0, 1.0, True, False))
    learner.first_action(np.zeros(2))
    learner.save(tmp_path / "two.npz")
    with pytest.raises(ValueError, match="has 2 state features, the environment has 1"):
        SavedPolicy(CHAIN, filename=str(tmp_path / "two.npz"))


def test_options_derive_from_signatures():
    assert set(option_specs(SavedPolicy)) == {"filename", "seed"}
    assert set(option_specs(Sarsa)) == {
        "alpha",
        "gamma",
        "epsilon",
        "lambda",
        "initialvalue",
        "seed",
    }
    assert option_specs(Dyna)["k"].default == 1000
