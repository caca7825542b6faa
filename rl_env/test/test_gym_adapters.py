import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from rl_common import InvalidActionError
from rl_env import ENVIRONMENTS
from rl_env.gym_adapters import GYM_IDS, GymEnvironment, TexploreGymEnv


def test_every_domain_is_registered():
    assert set(GYM_IDS) == set(ENVIRONMENTS)
    assert GYM_IDS["taxi"] == "rl_env/Taxi-v0" and GYM_IDS["mcar"] == "rl_env/MountainCar-v0"


@pytest.mark.parametrize("name", sorted(ENVIRONMENTS))
def test_gymnasium_checker_passes(name):
    env = gymnasium.make(GYM_IDS[name])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    assert not [w for w in caught if "rl_env" in str(w.filename)]
    assert env.spec.max_episode_steps == ENVIRONMENTS[name].max_steps


def rollout(env, seed, steps=60):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append(np.append(obs, reward))
        if terminated or truncated:
            obs, _ = env.reset()
    return np.concatenate(out)


def test_seeded_reset_reproduces_the_run():
    env = gymnasium.make("rl_env/FuelWorld-v0")
    assert np.array_equal(rollout(env, 3), rollout(env, 3))
    assert not np.array_equal(rollout(env, 3), rollout(env, 4))


def test_terminated_and_truncated():
    env = gymnasium.make("rl_env/Taxi-v0", stochastic=False)
    env.reset(seed=0)
    domain = env.unwrapped.domain
    domain.ns, domain.ew, domain.passenger, domain.destination = 4, 0, 4, 0
    _, reward, terminated, truncated, _ = env.step(5)
    assert (reward, terminated, truncated) == (20.0, True, False)
    car = gymnasium.make("rl_env/Car2to7-v0")
    car.reset(seed=1)
    ends = [car.step(0)[2:4] for _ in range(100)]
    assert ends[-1] == (False, True) and not any(t for pair in ends[:-1] for t in pair)


def test_options_and_errors():
    assert gymnasium.make("rl_env/TwoRooms-v0", delay=2).unwrapped.domain.delay == 2
    with pytest.raises(ValueError, match="reset\\(seed"):
        TexploreGymEnv("taxi", seed=3)
    env = TexploreGymEnv("taxi")
    env.reset(seed=0)
    with pytest.raises(InvalidActionError):
        env.step(6)


def test_gym_environment_box_observations():
    env = GymEnvironment("CartPole-v1", seed=5)
    desc = env.description
    assert (desc.num_actions, desc.num_states, desc.title) == (2, 4, "Gymnasium CartPole-v1")
    assert np.isfinite(desc.max_state).all() and desc.max_state[1] == 1e6
    states, rewards = [env.sensation()], []
    while not env.terminal():
        rewards.append(env.apply(1))
        states.append(env.sensation())
    assert set(rewards) == {1.0} and 3 < len(rewards) < 100
    with pytest.raises(InvalidActionError):
        env.apply(0)
    again = GymEnvironment("CartPole-v1", seed=5)
    assert np.array_equal(again.sensation(), states[0])
    env.reset()
    assert not env.terminal()


def test_gym_environment_tells_truncation_from_termination():
    gymnasium.register(id="rl_env_test/TaxiCut-v0", entry_point=TexploreGymEnv,
                       kwargs={"name": "taxi", "stochastic": False}, max_episode_steps=3)
    env = GymEnvironment("rl_env_test/TaxiCut-v0", seed=0)
    for _ in range(3):
        assert not env.terminal() and not env.truncated()
        env.apply(0)  # moving cannot deliver the passenger
    assert env.terminal() and env.truncated()
    with pytest.raises(InvalidActionError):
        env.apply(0)
    env.reset()
    assert not env.terminal() and not env.truncated()
    pole = GymEnvironment("CartPole-v1", seed=5)
    while not pole.terminal():
        pole.apply(1)  # falls long before the 500-step limit
    assert not pole.truncated()


def test_gym_environment_discrete_observations_and_bounds():
    env = GymEnvironment("FrozenLake-v1", stochastic=True, seed=1)
    assert env.description.min_state.tolist() == [0.0]
    assert env.description.max_state.tolist() == [15.0] and env.num_actions == 4
    assert env.sensation().tolist() == [0.0]
    bounded = GymEnvironment("CartPole-v1", min_state=[-3, -4, -1, -5], max_state=[3, 4, 1, 5])
    assert bounded.description.max_state.tolist() == [3, 4, 1, 5]
    with pytest.raises(ValueError, match="need 4 values"):
        GymEnvironment("CartPole-v1", min_state=[0.0])


@pytest.mark.parametrize(
    "gym_id,match",
    [("Pendulum-v1", "action space must be Discrete"), ("NoSuch-v0", "cannot make")],
)
def test_gym_environment_rejects(gym_id, match):
    with pytest.raises(ValueError, match=match):
        GymEnvironment(gym_id)
