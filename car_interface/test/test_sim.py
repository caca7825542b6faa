"""The simulated car: rl_env's car domain step for step, lags, delay, hold, bad commands."""

import numpy as np
import pytest

from car_interface.sim import SimCar
from rl_env.envs.carvelocity import CarVelocity


@pytest.mark.parametrize("lag", [True, False])
def test_sim_car_equals_the_car_domain_step_for_step(lag):
    rng = np.random.default_rng(7)
    car = CarVelocity(start=2, target=5, lag=lag, seed=4)
    for _episode in range(3):
        car.reset()
        sim = SimCar(brake_lag=lag)
        sim.reset(car.velocity, car.throttle_target, car.brake_target)
        for _ in range(200):
            # the domain's step acts on the pedal targets set before its action
            sim.command(car.throttle_target, car.brake_target)
            car.apply(int(rng.integers(5)))
            sim.step()
            assert sim.current() == (car.velocity, car.throttle, car.brake)


def test_sensor_delay_reports_readings_that_many_steps_old():
    fresh, delayed = SimCar(), SimCar(sensor_delay=2)
    history = []
    for car in (fresh, delayed):
        car.command(0.4, 0.0)
    for _ in range(6):
        history.append(fresh.step())
        reading = delayed.step()
    assert reading == history[-3] and reading != history[-1]


def test_after_a_reset_the_car_holds_until_the_next_command():
    car = SimCar()
    car.command(0.4, 0.0)
    car.step()
    car.reset(2.0)
    for _ in range(5):
        assert car.step().velocity == 2.0
    car.command(0.0, 0.0)
    assert car.step().velocity > 2.0  # the idling engine pulls towards 3.1 m/s


def test_throttle_lag_moves_the_throttle_gradually():
    car = SimCar(throttle_lag=True)
    car.command(0.4, 0.0)
    positions = [car.step().throttle for _ in range(30)]
    assert positions[0] == 0.0 and 0.0 < positions[3] < 0.4
    assert positions[-1] == pytest.approx(0.4, abs=0.02)


@pytest.mark.parametrize("throttle,brake", [(float("nan"), 0.0), (0.5, 0.0), (0.0, -0.1),
                                            (0.0, float("inf"))])
def test_bad_commands_are_rejected_and_the_previous_one_stays(throttle, brake):
    car = SimCar()
    car.command(0.2, 0.0)
    with pytest.raises(ValueError, match="command must be a number in"):
        car.command(throttle, brake)
    assert (car.throttle_target, car.brake_target) == (0.2, 0.0)


def test_float32_rounding_of_a_full_pedal_is_accepted():
    car = SimCar()
    car.command(float(np.float32(0.4)), float(np.float32(1.0)))
    assert (car.throttle_target, car.brake_target) == (0.4, 1.0)
