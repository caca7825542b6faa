"""The car interface's logic without ROS: states, rewards, pedals, episodes and safety."""

import math

import numpy as np
import pytest

from car_interface.interface import (
    BRAKE,
    THROTTLE,
    VELOCITY,
    CarInterface,
    InterfaceConfig,
    PedalCommand,
    Phase,
    check_sensor,
    clamp_command,
)
from rl_env.envs.carvelocity import CarVelocity


def feed(iface, now, velocity, throttle=0.0, brake=0.0):
    for name, value in ((VELOCITY, velocity), (THROTTLE, throttle), (BRAKE, brake)):
        iface.sensor(name, value, now)


def started(config=None):
    """An interface whose start state (v = 2) is out, at time 0."""
    iface = CarInterface(config or InterfaceConfig())
    feed(iface, 0.0, 2.0)
    result = iface.tick(0.0)
    assert iface.phase is Phase.STARTING and result.state is not None
    return iface, result


def test_start_state_is_target_velocity_and_pedals_with_reward_zero():
    iface = CarInterface(InterfaceConfig(target_velocity=5.0))
    feed(iface, 0.0, 3.0, 0.1, 0.0)
    first = iface.tick(0.0)  # too far from the start velocity: ask for a reset
    assert first.reset and first.state is None and iface.phase is Phase.RESET
    feed(iface, 0.05, 2.1, 0.1, 0.0)
    result = iface.tick(0.05)
    np.testing.assert_array_equal(result.state.state, [5.0, 2.1, 0.1, 0.0])
    assert result.state.reward == 0.0 and not result.state.terminal
    assert iface.phase is Phase.STARTING


def test_rewards_pay_the_state_the_action_was_taken_in_and_the_episode_ends_terminal():
    iface, _ = started(InterfaceConfig(episode_steps=3))
    velocities = [2.0, 2.5, 3.5, 4.5]
    rewards = []
    for k in range(1, 4):
        assert iface.action(0, k * 0.1 - 0.05) is not None
        feed(iface, k * 0.1, velocities[k])
        result = iface.tick(k * 0.1)
        rewards.append(result.state.reward)
        assert result.state.terminal == (k == 3)
        assert result.state.state[1] == velocities[k]
    assert rewards == [-30.0, -25.0, -15.0]
    assert iface.phase is Phase.ENDED
    assert iface.action(1, 0.35) is None  # nothing waits for an action after the terminal
    record = iface.episode_info(-70.0)
    assert record.reward == -70.0 and record.agent_reward == -70.0 and record.steps == 3
    assert record.periods == pytest.approx((0.1, 0.1))
    assert iface.phase is Phase.RESET and iface.episode == 2 and iface.records == [record]


def test_actions_move_the_pedals_exactly_as_the_car_domain_does():
    rng = np.random.default_rng(3)
    car = CarVelocity(start=2, target=5, seed=1)
    iface, _ = started(InterfaceConfig(episode_steps=10_000))
    iface.throttle_level, iface.brake_level = round(car.throttle_target * 10), 0
    for step in range(400):
        action = int(rng.integers(5))
        car.apply(action)
        command = iface.action(action, step * 0.1)
        assert command == PedalCommand(car.throttle_target, car.brake_target), step
        feed(iface, step * 0.1 + 0.05, 2.0)
        iface.tick(step * 0.1 + 0.05)


def test_commands_are_clamped():
    assert clamp_command(0.7, -0.2) == PedalCommand(0.4, 0.0)
    assert clamp_command(-1.0, 3.0) == PedalCommand(0.0, 1.0)
    assert clamp_command(float("nan"), 0.3) == PedalCommand(0.0, 0.3)
    with pytest.raises(ValueError, match="brake command is NaN"):
        clamp_command(0.1, float("nan"))


def test_bad_actions_are_rejected_and_leave_the_pedals():
    iface, _ = started()
    iface.action(1, 0.01)
    with pytest.raises(ValueError, match="action must be 0-4, got 7"):
        iface.action(7, 0.02)
    assert (iface.throttle_level, iface.brake_level) == (1, 0)


@pytest.mark.parametrize(
    "name,value,message",
    [
        (VELOCITY, float("nan"), "velocity reading is not finite"),
        (VELOCITY, float("inf"), "velocity reading is not finite"),
        (VELOCITY, 12.5, "outside \\[0, 12\\]"),
        (THROTTLE, 0.5, "outside \\[0, 0.4\\]"),
        (BRAKE, -0.2, "outside \\[0, 1\\]"),
        ("steering", 0.0, "unknown sensor 'steering'"),
    ],
)
def test_nan_and_out_of_range_readings_are_rejected_and_the_last_good_one_stays(
    name, value, message
):
    iface = CarInterface(InterfaceConfig())
    feed(iface, 0.0, 2.0, 0.1, 0.2)
    before = dict(iface.readings)
    with pytest.raises(ValueError, match=message):
        iface.sensor(name, value, 0.1)
    assert iface.readings == before


def test_readings_just_outside_the_range_are_clipped():
    assert check_sensor(VELOCITY, 12.03, 0.05) == 12.0
    assert check_sensor(BRAKE, -0.01, 0.05) == 0.0
    assert check_sensor(THROTTLE, 0.25, 0.0) == 0.25


def test_stale_sensor_commands_the_safe_state_and_pauses_the_episode():
    iface, _ = started(InterfaceConfig(sensor_timeout=0.5, safe_brake=0.3))
    iface.action(1, 0.01)
    iface.sensor(VELOCITY, 2.2, 0.6)  # throttle and brake stay silent since t = 0
    result = iface.tick(0.6)
    assert result.command == PedalCommand(0.0, 0.3) and result.state is None
    assert result.logs[0][0] == "error" and "throttle, brake" in result.logs[0][1]
    assert iface.tick(0.7).logs == []  # logged once per stale spell
    feed(iface, 0.8, 2.3)
    resumed = iface.tick(0.8)
    assert resumed.state is not None and resumed.logs == [("info", "sensors fresh again")]
    # the safe state is the pedals' new target: the agent goes on from brake 0.3
    assert resumed.command == PedalCommand(0.0, 0.3)


def test_silent_agent_gets_the_safe_state_but_the_first_action_may_take_its_time():
    iface, _ = started(InterfaceConfig(agent_timeout=0.3))
    feed(iface, 5.0, 2.0)
    assert iface.tick(5.0).command is None  # waiting for the first action: no deadline
    iface.action(1, 5.0)
    feed(iface, 5.1, 2.0)
    assert iface.tick(5.1).command == PedalCommand(0.1, 0.0)
    feed(iface, 5.5, 2.1)
    result = iface.tick(5.5)  # no action for the state of t = 5.1
    assert result.command == PedalCommand(0.0, 0.5)
    assert result.logs[0][0] == "error" and "not answered" in result.logs[0][1]
    assert result.state is not None and iface.late_actions == 1


def test_shutdown_commands_the_safe_state():
    iface, _ = started(InterfaceConfig(safe_brake=0.8))
    iface.action(1, 0.01)
    assert iface.shutdown() == PedalCommand(0.0, 0.8)
    assert iface.command_range == [0.0, 0.1, 0.0, 0.8]


@pytest.mark.parametrize(
    "options,message",
    [
        ({"safe_brake": 0.55}, "safe_brake must be a multiple of 0.1"),
        ({"safe_brake": 1.1}, "safe_brake must be a multiple of 0.1"),
        ({"episode_steps": 0}, "episode_steps must be >= 1"),
        ({"target_velocity": 13.0}, "target_velocity must be in"),
        ({"sensor_timeout": 0.0}, "sensor_timeout must be > 0"),
        ({"range_tolerance": math.nan}, "range_tolerance must be >= 0"),
    ],
)
def test_bad_settings_are_rejected(options, message):
    with pytest.raises(ValueError, match=message):
        InterfaceConfig(**options)
