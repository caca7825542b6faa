import numpy as np
import pytest

from rl_env.envs.carvelocity import (
    BRAKE_DOWN,
    BRAKE_UP,
    NOTHING,
    THROTTLE_DOWN,
    THROTTLE_UP,
    CarVelocity,
    acceleration,
)


def place(env, velocity, throttle_level=0, brake_level=0, target=None):
    env.velocity = velocity
    if target is not None:
        env.target = target
    env._place(throttle_level, brake_level)


def test_description_and_planner_bins():
    env = CarVelocity(seed=0)
    assert env.num_actions == 5 and not env.episodic and env.stochastic
    assert env.min_state.tolist() == [0, 0, 0, 0]
    assert env.max_state.tolist() == [12, 12, 0.4, 1.0]
    assert (env.min_reward, env.max_reward) == (-120.0, 0.0)
    assert env.planner_bins == (12, 120, 4, 10)
    assert CarVelocity(random_velocities=True).planner_bins == (12, 48, 4, 10)
    assert env.description.title == "Car Velocity 2 to 7 m/s"
    assert CarVelocity(start=2, target=5, lag=True).description.title == (
        "Car Velocity 2 to 5 m/s, brake lag"
    )
    assert CarVelocity(random_velocities=True).description.title == (
        "Car Velocity random velocities"
    )
    with pytest.raises(ValueError, match="target velocity"):
        CarVelocity(target=13)
    with pytest.raises(ValueError, match="start velocity"):
        CarVelocity(start=-1)


@pytest.mark.parametrize("start,target", [(2, 7), (7, 2), (2, 5)])
def test_fixed_start_states(start, target):
    env = CarVelocity(start=start, target=target, seed=1)
    throttles = set()
    for _ in range(200):
        env.reset()
        s = env.sensation()
        assert s[:2].tolist() == [target, start] and s[3] == 0.0
        assert (env.throttle, env.brake, env.brake_speed) == (s[2], 0.0, 0.0)
        throttles.add(s[2])
    assert throttles == {0.0, 0.1, 0.2, 0.3, 0.4}


def test_random_velocities_are_integers_0_to_11():
    env = CarVelocity(random_velocities=True, seed=2)
    targets, starts = [], []
    for _ in range(1200):
        env.reset()
        targets.append(env.sensation()[0])
        starts.append(env.sensation()[1])
    for values in (targets, starts):
        counts = np.bincount(np.array(values, dtype=int), minlength=12)
        assert len(counts) == 12 and counts.min() > 60
        assert all(v == int(v) for v in values)


def test_acceleration_formula():
    assert acceleration(3.1, 0.0, 0.0) == pytest.approx(0.0)
    assert acceleration(2.0, 0.2, 0.0) == pytest.approx(0.01 * (9.61 - 4.0) + 9.81 * 0.2)
    assert acceleration(10.0, 0.0, 0.5) == pytest.approx(0.01 * (9.61 - 100.0) - 9.81 * 0.5)


def test_reward_first_then_velocity_update():
    env = CarVelocity(seed=0)
    place(env, 2.0, throttle_level=2)
    assert env.apply(NOTHING) == pytest.approx(-50.0)  # for v = 2 before the step
    v1 = 2.0 + (0.01 * (9.61 - 4.0) + 9.81 * 0.2) / 10  # 2.20181
    assert env.velocity == pytest.approx(v1)
    assert env.apply(NOTHING) == pytest.approx(-10 * (7.0 - v1))  # -47.9819, from v1


def test_action_acts_from_the_next_step():
    env = CarVelocity(seed=0)
    place(env, 3.1)
    env.apply(THROTTLE_UP)  # pedals still at 0 during this step: v stays at the idle speed
    assert env.velocity == pytest.approx(3.1) and env.throttle_target == 0.1
    env.apply(NOTHING)
    assert env.throttle == 0.1 and env.velocity == pytest.approx(3.1 + 0.0981)


def test_throttle_brake_coupling_and_limits():
    env = CarVelocity(seed=0)
    place(env, 5.0)
    for expected in (0.1, 0.2, 0.3, 0.4, 0.4):
        env.apply(THROTTLE_UP)
        assert env.sensation()[2:].tolist() == [expected, 0.0]
    env.apply(BRAKE_UP)  # adjusting the brake zeroes the throttle
    assert env.sensation()[2:].tolist() == [0.0, 0.1]
    env.apply(THROTTLE_DOWN)  # and the other way round
    assert env.sensation()[2:].tolist() == [0.0, 0.0]
    env.apply(BRAKE_DOWN)
    assert env.sensation()[2:].tolist() == [0.0, 0.0]
    place(env, 5.0, brake_level=3)
    env.apply(THROTTLE_UP)
    assert env.sensation()[2:].tolist() == [0.1, 0.0]


def test_brake_walks_every_tenth_both_ways():
    # the release's float truncation made brake down go 1.0 -> 0.8 and 0.7 -> 0.5
    env = CarVelocity(seed=0)
    place(env, 6.0)
    up = []
    for _ in range(11):
        env.apply(BRAKE_UP)
        up.append(env.sensation()[3])
    down = []
    for _ in range(11):
        env.apply(BRAKE_DOWN)
        down.append(env.sensation()[3])
    assert up == [k / 10 for k in range(1, 11)] + [1.0]
    assert down == [k / 10 for k in range(9, -1, -1)] + [0.0]


def test_brake_without_lag_is_immediate():
    env = CarVelocity(seed=0)
    place(env, 10.0)
    env.brake_level = 10  # target full brake, pedal still up
    env.apply(NOTHING)
    assert env.brake == 1.0
    assert env.velocity == pytest.approx(10.0 + (0.01 * (9.61 - 100.0) - 9.81) / 10)


def test_brake_lag_dynamics():
    env = CarVelocity(lag=True, seed=0)
    place(env, 10.0)
    env.brake_level = 10
    brakes, speeds = [], []
    for _ in range(3):
        env.apply(NOTHING)
        brakes.append(env.brake)
        speeds.append(env.brake_speed)
    # speed += (3 (target - brake) - speed) * 0.3; brake += old speed / 10
    assert speeds == pytest.approx([0.9, 1.53, 1.89])
    assert brakes == pytest.approx([0.0, 0.09, 0.243])
    lagged = env.velocity
    plain = CarVelocity(seed=0)
    place(plain, 10.0)
    plain.brake_level = 10
    for _ in range(3):
        plain.apply(NOTHING)
    assert plain.velocity < lagged - 2.0  # the lagging brake has barely started


def test_lagged_brake_settles_on_target_and_stays_in_range():
    env = CarVelocity(lag=True, seed=0)
    place(env, 8.0, brake_level=0)
    env.brake_level = 6
    for _ in range(100):
        env.apply(NOTHING)
        assert 0.0 <= env.brake <= 1.0
    assert env.brake == pytest.approx(0.6, abs=1e-3)


def test_velocity_clipped_to_0_and_12():
    env = CarVelocity(seed=0)
    place(env, 0.5, brake_level=10)
    env.apply(NOTHING)
    assert env.velocity == 0.0
    place(env, 11.99, throttle_level=4)
    env.apply(NOTHING)
    assert env.velocity == 12.0


def test_stochastic_only_sets_the_flag():
    def run(stochastic):
        env, rng, out = CarVelocity(stochastic=stochastic, seed=3), np.random.default_rng(9), []
        for step in range(300):
            if step % 100 == 0:
                env.reset()
            out.append((env.apply(int(rng.integers(5))), *env.sensation()))
        return out

    assert run(True) == run(False)
    assert not CarVelocity(stochastic=False).stochastic


@pytest.mark.parametrize("random_velocities", [False, True])
def test_seed_experiences(random_velocities):
    env = CarVelocity(random_velocities=random_velocities, lag=True, seed=4)
    env.apply(BRAKE_UP)
    before = (env.sensation(), env.brake, env.brake_speed)
    seeds = env.seed_experiences()
    after = (env.sensation(), env.brake, env.brake_speed)
    assert np.array_equal(before[0], after[0]) and before[1:] == after[1:]
    assert len(seeds) == 25 and [s.action for s in seeds] == [0, 1, 2, 3, 4] * 5
    targets = {s.state[0] for s in seeds}
    if random_velocities:
        assert len(targets) > 3 and all(t == int(t) for t in targets)
    else:
        assert targets == {7.0}
    replay = CarVelocity(lag=True, seed=0)
    for seed in seeds:
        target, velocity, throttle, brake = seed.state
        assert 0.0 <= velocity < 11.0 and (throttle == 0.0 or brake == 0.0) and brake <= 0.9
        assert not seed.terminal and seed.reward == pytest.approx(-10 * abs(velocity - target))
        place(replay, velocity, round(throttle * 10), round(brake * 10), target=target)
        assert replay.apply(seed.action) == seed.reward
        assert np.array_equal(replay.sensation(), seed.next_state)
    assert any(s.state[2] > 0 for s in seeds) and any(s.state[3] > 0 for s in seeds)


def test_same_seed_same_run():
    def run(seed):
        env = CarVelocity(random_velocities=True, lag=True, seed=seed)
        rng, out = np.random.default_rng(9), []
        for step in range(500):
            if step % 100 == 0:
                env.reset()
            out.append((env.apply(int(rng.integers(5))), *env.sensation()))
        return out

    assert run(3) == run(3)
    assert run(3) != run(4)


@pytest.mark.parametrize("random_velocities,lag", [(False, False), (True, True)])
def test_long_random_runs_in_range_and_never_terminal(random_velocities, lag):
    env = CarVelocity(random_velocities=random_velocities, lag=lag, seed=5)
    rng = np.random.default_rng(0)
    rewards = []
    for step in range(10000):
        if step % 100 == 0:
            env.reset()
        rewards.append(env.apply(int(rng.choice(5, p=[0.1, 0.5, 0.1, 0.2, 0.1]))))
        s = env.sensation()
        assert np.all(s >= env.min_state) and np.all(s <= env.max_state)
        assert not env.terminal()
    assert env.min_reward <= min(rewards) and max(rewards) <= env.max_reward
