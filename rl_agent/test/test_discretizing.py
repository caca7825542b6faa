import numpy as np
import pytest

from rl_agent import agent_options, make_agent
from rl_agent.agents.discretizing import Discretizing
from rl_agent.agents.qlearner import QLearner
from rl_common import Experience
from rl_env import make


def run_episodes(agent, env, episodes: int, cap: int = 300) -> None:
    for _ in range(episodes):
        env.reset()
        action = agent.first_action(env.sensation())
        for _ in range(cap):
            reward = env.apply(action)
            if env.terminal():
                agent.last_action(reward)
                break
            action = agent.next_action(reward, env.sensation())


def test_tabular_agents_take_nstates_and_bins():
    for name in ("qlearner", "sarsa", "dyna", "savedpolicy"):
        options = agent_options(name)
        assert options["nstates"].default == 0 and options["bins"].default == ""
    assert "nstates" not in agent_options("random")


def test_no_grid_means_no_wrapper():
    env = make("taxi", seed=0)
    assert isinstance(make_agent("qlearner", env.description, seed=1), QLearner)


def test_mountain_car_table_stays_on_the_grid():
    env = make("mcar", seed=0)
    agent = make_agent("qlearner", env.description, seed=1, nstates=10)
    assert isinstance(agent, Discretizing)
    run_episodes(agent, env, 3)
    keys = np.array(list(agent.agent.q))
    # 11 grid points per feature at most, every key exactly a grid point
    assert len(keys) <= 11 * 11
    d = agent.discretizer
    assert all(np.array_equal(d.snap(k), k) for k in keys)
    idx = (keys - d.min_state) / d.width
    assert np.allclose(idx, np.round(idx))


def test_per_feature_bins_and_seed_experiences_are_snapped():
    env = make("mcar", seed=0)
    agent = make_agent("qlearner", env.description, seed=1, bins="4,0")
    seed = env.seed_experiences()
    agent.seed_with(seed)
    keys = np.array(list(agent.agent.q))
    width = (env.description.max_state[0] - env.description.min_state[0]) / 4
    steps = (keys[:, 0] - env.description.min_state[0]) / width
    assert np.allclose(steps, np.round(steps))
    # the second feature (0 bins) is left exact
    assert set(keys[:, 1]) <= {e.state[1] for e in seed} | {e.next_state[1] for e in seed}


def test_rewards_pass_through_unrounded():
    env = make("fuelworld", seed=0)
    agent = make_agent("qlearner", env.description, seed=1, nstates=5, alpha=1.0, gamma=0.0)
    state = env.sensation()
    agent.seed_with([Experience(state, 0, -1.4, state, True)])
    key = tuple(agent.discretizer.snap(state).tolist())
    assert agent.agent.q.row(key)[0] == pytest.approx(-1.4)


def test_save_then_saved_policy_on_the_same_grid(tmp_path):
    env = make("mcar", seed=0, stochastic=False)
    learner = make_agent("qlearner", env.description, seed=1, nstates=8, epsilon=0.0)
    run_episodes(learner, env, 2)
    path = tmp_path / "q.npz"
    learner.save(path)
    policy = make_agent("savedpolicy", env.description, seed=1, nstates=8, filename=str(path))
    env.reset()
    state = env.sensation()
    key = tuple(learner.discretizer.snap(state).tolist())
    values = learner.agent.q.peek(key)
    assert values is not None
    if (values == values.max()).sum() == 1:
        assert policy.first_action(state) == int(values.argmax())


@pytest.mark.parametrize("bins", ["1,x", "3", "-1,2"])
def test_bad_bins_are_clear_errors(bins):
    env = make("mcar", seed=0)
    with pytest.raises(ValueError, match="bin"):
        make_agent("qlearner", env.description, bins=bins)


def test_negative_nstates_is_an_error():
    env = make("mcar", seed=0)
    with pytest.raises(ValueError, match="nstates"):
        make_agent("sarsa", env.description, nstates=-2)
