import math

import numpy as np
import pytest

from rl_common import InvalidActionError
from rl_env.envs.delay import DelayLine
from rl_env.envs.mountaincar import COAST, FORWARD, REVERSE, MountainCar


def place(env, pos, vel):
    env.pos, env.vel = pos, vel
    env._observed.fill((pos, vel))


def pump(state):
    """Push along the velocity: reaches the goal from rest in the valley."""
    return FORWARD if state[1] >= 0 else REVERSE


def test_description():
    env = MountainCar(seed=0)
    assert env.num_actions == 3 and env.episodic and env.stochastic
    assert env.min_state.tolist() == [-1.2, -0.07] and env.max_state.tolist() == [0.6, 0.07]
    assert (env.min_reward, env.max_reward) == (-1.0, 0.0)
    assert env.description.title == "Mountain Car"
    assert MountainCar(delay=2, stochastic=False).description.title == (
        "Mountain Car (delay 2, deterministic)"
    )
    with pytest.raises(ValueError, match="delay"):
        MountainCar(delay=-1)


def test_velocity_then_position_uses_the_new_velocity():
    env = MountainCar(stochastic=False, seed=0)
    place(env, -0.5, 0.01)
    assert env.apply(FORWARD) == -1.0
    vel = 0.01 + 0.001 - 0.0025 * math.cos(-1.5)
    pos, new_vel = env.sensation()
    assert new_vel == pytest.approx(vel, abs=1e-12)
    assert pos == pytest.approx(-0.5 + vel, abs=1e-12)  # not -0.5 + 0.01 (the old velocity)
    env.apply(COAST)
    vel2 = vel - 0.0025 * math.cos(3 * (-0.5 + vel))
    assert env.sensation() == pytest.approx([-0.5 + vel + vel2, vel2], abs=1e-12)


def test_velocity_clipped_both_ways():
    env = MountainCar(stochastic=False, seed=0)
    place(env, -0.2, -0.0695)
    env.apply(REVERSE)  # -0.0695 - 0.001 - 0.0025 cos(-0.6) = -0.0726
    assert env.sensation() == pytest.approx([-0.27, -0.07], abs=1e-12)
    place(env, -0.6, 0.0695)
    env.apply(FORWARD)  # 0.0695 + 0.001 - 0.0025 cos(-1.8) = 0.0711
    assert env.sensation() == pytest.approx([-0.53, 0.07], abs=1e-12)


def test_left_wall_stops_the_car():
    env = MountainCar(stochastic=False, seed=0)
    place(env, -1.18, -0.05)
    env.apply(REVERSE)
    assert env.sensation().tolist() == [-1.2, 0.0]
    env.apply(FORWARD)  # from rest at the wall the slope pushes right
    pos, vel = env.sensation()
    assert vel == pytest.approx(0.001 - 0.0025 * math.cos(-3.6)) and pos > -1.2


def test_goal_ends_the_episode_with_reward_zero():
    env = MountainCar(stochastic=False, seed=0)
    place(env, 0.55, 0.0695)
    assert not env.terminal()
    assert env.apply(FORWARD) == 0.0
    assert env.terminal() and env.sensation().tolist() == [0.6, 0.07]  # position clipped
    with pytest.raises(InvalidActionError):
        env.apply(COAST)


def test_deterministic_start_and_pumping_reaches_goal():
    env = MountainCar(stochastic=False, seed=0)
    assert env.sensation().tolist() == [0.0, 0.0]
    rewards = []
    while not env.terminal() and len(rewards) < 1000:
        rewards.append(env.apply(pump(env.sensation())))
    assert env.terminal() and rewards[-1] == 0.0 and set(rewards[:-1]) == {-1.0}
    env.reset()
    assert env.sensation().tolist() == [0.0, 0.0] and not env.terminal()


def test_random_starts():
    env = MountainCar(seed=1)
    starts = []
    for _ in range(2000):
        env.reset()
        starts.append(env.sensation())
    starts = np.array(starts)
    assert starts[:, 0].min() >= -1.2 and starts[:, 0].max() < 0.59
    assert starts[:, 0].min() < -1.15 and starts[:, 0].max() > 0.54
    assert np.abs(starts[:, 1]).max() <= 0.07 and starts[:, 1].min() < -0.065
    assert abs(starts[:, 0].mean() - (-1.2 + 0.59) / 2) < 0.03


def test_push_noise_is_uniform_half_unit():
    env = MountainCar(seed=2)
    pushes = []
    for _ in range(20000):
        place(env, -0.5, 0.0)
        env.apply(COAST)
        pushes.append((env.vel + 0.0025 * math.cos(-1.5)) / 0.001)
    pushes = np.array(pushes)
    assert pushes.min() >= -0.5 and pushes.max() <= 0.5
    assert pushes.min() < -0.49 and pushes.max() > 0.49
    assert abs(pushes.mean()) < 0.01 and abs(pushes.var() - 1 / 12) < 0.003


@pytest.mark.parametrize("stochastic", [False, True])
@pytest.mark.parametrize("delay", [1, 3])
def test_delayed_observations_are_exactly_d_steps_old(delay, stochastic):
    plain = MountainCar(stochastic=stochastic, seed=11)
    delayed = MountainCar(delay=delay, stochastic=stochastic, seed=11)
    obs, rewards = [plain.sensation()], []
    while not plain.terminal():
        action = pump(plain.sensation())
        rewards.append(plain.apply(action))
        obs.append(plain.sensation())
    actions = [pump(s) for s in obs[:-1]]
    seen, delayed_rewards = [delayed.sensation()], []
    for action in actions + [COAST] * delay:
        assert not delayed.terminal()
        delayed_rewards.append(delayed.apply(action))
        seen.append(delayed.sensation())
    assert delayed.terminal()
    expected = [obs[0]] * delay + obs
    assert np.array_equal(np.array(seen), np.array(expected))
    assert delayed_rewards == [-1.0] * delay + rewards


def test_delay_line():
    line = DelayLine(2)
    line.fill(0)
    assert [line.push(v) for v in (1, 2, 3, 4)] == [0, 0, 1, 2] and line.oldest == 2
    now = DelayLine(0)
    now.fill(5)
    assert now.push(6) == 6 and now.oldest == 6


@pytest.mark.parametrize("stochastic", [False, True])
def test_seed_experiences(stochastic):
    env = MountainCar(delay=2, stochastic=stochastic, seed=4)
    place(env, -0.3, 0.01)
    seeds = env.seed_experiences()
    assert env.sensation().tolist() == [-0.3, 0.01] and env.pos == -0.3  # car untouched
    assert len(seeds) == 4 and [s.action for s in seeds] == [FORWARD, REVERSE, COAST, FORWARD]
    goal = seeds[0]
    assert goal.state.tolist() == [0.58, 0.03] and goal.terminal and goal.reward == 0.0
    assert goal.next_state.tolist() == [0.6, pytest.approx(0.031 - 0.0025 * math.cos(1.74))]
    for seed in seeds[1:]:  # undelayed, noise-free transitions from random states
        assert np.all(seed.state >= env.min_state) and np.all(seed.state <= env.max_state)
        assert env.transition(*seed.state, seed.action) == tuple(seed.next_state)
        assert seed.reward == (0.0 if seed.terminal else -1.0)
    assert len({tuple(s.state) for s in seeds}) == 4


def test_same_seed_same_run():
    def run(seed, delay=0):
        env, rng, out = MountainCar(delay=delay, seed=seed), np.random.default_rng(9), []
        for _ in range(2000):
            if env.terminal():
                env.reset()
            out.append((env.apply(int(rng.integers(3))), *env.sensation()))
        return out

    assert run(3) == run(3)
    assert run(3) != run(4)
    assert run(3, delay=2) == run(3, delay=2)


@pytest.mark.parametrize("delay", [0, 2])
def test_sensations_stay_in_range(delay):
    env, rng = MountainCar(delay=delay, seed=5), np.random.default_rng(0)
    episodes = 0
    for _ in range(20000):
        if env.terminal():
            env.reset()
            episodes += 1
        env.apply(FORWARD if rng.random() < 0.5 else int(rng.integers(3)))
        s = env.sensation()
        assert np.all(s >= env.min_state) and np.all(s <= env.max_state)
    assert episodes > 0
