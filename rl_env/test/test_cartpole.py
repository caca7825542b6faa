import math

import numpy as np
import pytest

from rl_common import InvalidActionError
from rl_env.envs.cartpole import LEFT, RIGHT, TAU, CartPole, failed


def place(env, *state):
    env.state = np.array(state, dtype=float)


def test_description():
    env = CartPole(seed=0)
    assert env.num_actions == 2 and env.episodic and env.stochastic
    theta = math.radians(12) + 0.02 * math.pi
    assert env.min_state.tolist() == pytest.approx([-2.5, -3.0, -theta, -math.pi])
    assert env.max_state.tolist() == pytest.approx([2.5, 3.0, theta, math.pi])
    assert (env.min_reward, env.max_reward) == (0.0, 1.0)
    assert CartPole(stochastic=False).description.title == "Cart-Pole (deterministic)"


def test_euler_step_from_rest():
    # upright at rest, F = +10 N: x_acc = 400/41 m/s^2, theta_acc = -600/41 rad/s^2
    env = CartPole(stochastic=False, seed=0)
    assert env.sensation().tolist() == [0, 0, 0, 0]
    assert env.apply(RIGHT) == 1.0
    assert env.sensation() == pytest.approx([0.0, 8 / 41, 0.0, -12 / 41], abs=1e-12)
    env.apply(LEFT)  # positions move with the velocities from before the step
    x, x_dot, theta, theta_dot = env.sensation()
    assert (x, theta) == pytest.approx((TAU * 8 / 41, -TAU * 12 / 41), abs=1e-12)
    assert x_dot < 8 / 41 and theta_dot > -12 / 41


def test_push_left_mirrors_push_right():
    env = CartPole(stochastic=False, seed=0)
    place(env, 0.1, 0.2, 0.05, -0.1)
    env.apply(LEFT)
    left = env.sensation()
    place(env, -0.1, -0.2, -0.05, 0.1)
    env.apply(RIGHT)
    assert env.sensation() == pytest.approx(-left, abs=1e-12)


def test_failure_thresholds():
    limit = math.radians(12)
    assert not failed(np.array([2.4, 0, limit, 0])) and not failed(np.array([-2.4, 0, -limit, 0]))
    assert failed(np.array([2.4001, 0, 0, 0])) and failed(np.array([-2.4001, 0, 0, 0]))
    assert failed(np.array([0, 0, limit + 1e-6, 0])) and failed(np.array([0, 0, -limit - 1e-6, 0]))


def test_failing_step_rewards_zero_and_ends():
    env = CartPole(stochastic=False, seed=0)
    place(env, 2.39, 1.0, 0.0, 0.0)
    assert env.apply(RIGHT) == 0.0  # x = 2.41
    assert env.terminal() and env.sensation()[0] == pytest.approx(2.41)
    with pytest.raises(InvalidActionError):
        env.apply(LEFT)
    place(env, 0.0, 0.0, 0.2, 1.0)
    assert env.apply(RIGHT) == 0.0 and env.terminal()  # theta = 0.22 rad > 12 deg
    place(env, 0.0, 0.0, 0.2, 0.4)
    assert env.apply(RIGHT) == 1.0 and not env.terminal()  # theta = 0.208 rad


def test_velocities_are_clipped():
    env = CartPole(stochastic=False, seed=0)
    place(env, 0.0, 2.99, 0.0, 0.0)
    env.apply(RIGHT)
    assert env.sensation()[1] == 3.0
    place(env, 0.0, -2.99, 0.0, 0.0)
    env.apply(LEFT)
    assert env.sensation()[1] == -3.0
    place(env, 0.0, 0.0, 0.2, 3.1)
    env.apply(LEFT)  # the pole falls right and the cart is pushed left
    assert env.sensation()[3] == math.pi


def test_force_noise_is_uniform_five_newtons():
    env = CartPole(seed=1)
    forces = []
    for _ in range(20000):
        place(env, 0, 0, 0, 0)
        env.apply(RIGHT)
        forces.append(env.sensation()[1] / TAU * 41 / 40)  # x_acc = 40 F / 41 when upright
    forces = np.array(forces)
    assert forces.min() >= 5.0 - 1e-9 and forces.max() <= 15.0 + 1e-9
    assert forces.min() < 5.1 and forces.max() > 14.9
    assert abs(forces.mean() - 10.0) < 0.05 and abs(forces.std() - 10 / math.sqrt(12)) < 0.05


def test_start_states():
    env = CartPole(seed=2)
    starts = []
    for _ in range(2000):
        env.reset()
        starts.append(env.sensation())
    starts = np.array(starts)
    half = np.array([0.5, 0.5, 0.0625, 0.0625])
    assert np.all(np.abs(starts) <= half) and np.all(np.abs(starts).max(axis=0) > 0.95 * half)
    assert np.all(np.abs(starts.mean(axis=0)) < 0.05 * half)
    deterministic = CartPole(stochastic=False, seed=2)
    deterministic.apply(LEFT)
    deterministic.reset()
    assert deterministic.sensation().tolist() == [0, 0, 0, 0]


@pytest.mark.parametrize("stochastic", [False, True])
def test_seed_experiences(stochastic):
    env = CartPole(stochastic=stochastic, seed=3)
    before = env.sensation()
    seeds = env.seed_experiences()
    assert np.array_equal(env.sensation(), before)
    assert [s.state.tolist() for s in seeds] == [
        [-2.4, -0.1, 0, 0], [2.4, 0.2, 0.1, 0.2], [0.4, 0.3, 0.2, 0.3], [-0.3, 0.05, -0.2, -0.4]
    ]
    assert [s.action for s in seeds] == [LEFT, RIGHT, LEFT, RIGHT]
    assert [s.terminal for s in seeds] == [True, True, False, False]
    assert [s.reward for s in seeds] == [0.0, 0.0, 1.0, 1.0]
    assert seeds[0].next_state[0] == pytest.approx(-2.402)
    assert seeds[2].next_state[2] == pytest.approx(0.206)
    for seed in seeds:  # the noise-free outcome, also in the stochastic domain
        assert np.array_equal(seed.next_state, CartPole.transition(seed.state, seed.action))
    assert seeds[0].next_state[1] == pytest.approx(-0.1 - TAU * 400 / 41)


def test_same_seed_same_run():
    def run(seed):
        env, rng, out = CartPole(seed=seed), np.random.default_rng(9), []
        for _ in range(1000):
            if env.terminal():
                env.reset()
            out.append((env.apply(int(rng.integers(2))), *env.sensation()))
        return out

    assert run(3) == run(3)
    assert run(3) != run(4)


@pytest.mark.parametrize("stochastic", [False, True])
def test_sensations_stay_in_range_even_when_failing(stochastic):
    env, rng = CartPole(stochastic=stochastic, seed=5), np.random.default_rng(0)
    failures, largest = 0, np.zeros(4)
    for _ in range(20000):
        if env.terminal():
            env.reset()
            failures += 1
        # mostly one way for long runs that hit the velocity clips and the edges
        env.apply(RIGHT if rng.random() < 0.8 else LEFT)
        s = env.sensation()
        assert np.all(s >= env.min_state) and np.all(s <= env.max_state)
        largest = np.maximum(largest, np.abs(s))
    assert failures > 100
    assert largest[2] > math.radians(12) + 0.05 and largest[3] == math.pi  # past 12 degrees
