"""The simulated car, without ROS: rl_env's car velocity dynamics behind pedal commands.

Each :meth:`SimCar.step` is one 1/10 s step of :class:`rl_env.envs.carvelocity.CarVelocity`
(the same functions: the pedals move towards their commanded positions, the brake with the
release's lag, then the velocity follows ``acceleration``), driven by the latest command
instead of the agent's actions. Options the release's domain lacks: a throttle that lags as
the brake does, and sensor readings that are ``sensor_delay`` steps old. After
:meth:`SimCar.reset` the car holds its start velocity until the next command, as a car's
own controller would hand over at the start of an episode.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

from rl_env.envs.carvelocity import MAX_BRAKE, MAX_THROTTLE, MAX_VEL, lagged_pedal, next_velocity


class Reading(NamedTuple):
    """What the car's sensors report: velocity (m/s), throttle and brake positions."""

    velocity: float
    throttle: float
    brake: float


class SimCar:
    """A simulated car at 10 Hz.

    Args:
        start_velocity: the velocity of :meth:`reset` when none is given (m/s).
        brake_lag: the brake reaches its command with the release's second-order lag
            (else at once).
        throttle_lag: the throttle lags in the same way (the release's is immediate).
        sensor_delay: the readings are this many steps old (0: the current step's).
    """

    def __init__(
        self,
        *,
        start_velocity: float = 2.0,
        brake_lag: bool = True,
        throttle_lag: bool = False,
        sensor_delay: int = 0,
    ) -> None:
        if sensor_delay < 0:
            raise ValueError(f"sensor_delay must be >= 0 steps, got {sensor_delay}")
        self.start_velocity = start_velocity
        self.brake_lag, self.throttle_lag = brake_lag, throttle_lag
        self.sensor_delay = sensor_delay
        self.velocity = self.throttle = self.brake = 0.0
        self.throttle_speed = self.brake_speed = 0.0
        self.throttle_target = self.brake_target = 0.0
        self.held = False
        self._readings: deque[Reading] = deque(maxlen=sensor_delay + 1)
        self.reset(start_velocity)

    def reset(self, velocity: float | None = None, throttle: float = 0.0,
              brake: float = 0.0) -> None:
        """Put the car at ``velocity`` (default: the start velocity), held there.

        The pedals rest on ``throttle`` and ``brake``, which are also their commands; the
        car holds until the next command.

        Raises:
            ValueError: if a value is not finite or out of its range.
        """
        velocity = _check("velocity", self.start_velocity if velocity is None else velocity,
                          MAX_VEL)
        self.command(throttle, brake)
        self.velocity, self.throttle, self.brake = (
            velocity, self.throttle_target, self.brake_target
        )
        self.throttle_speed = self.brake_speed = 0.0
        self.held = True
        self._readings.clear()
        self._readings.extend([self.current()] * (self.sensor_delay + 1))

    def command(self, throttle: float, brake: float) -> None:
        """Set the commanded pedal positions (and release a hold).

        Raises:
            ValueError: if a command is not finite or out of its range by more than
                TOLERANCE (the previous command stays; within it, it is clipped).
        """
        throttle = _check("throttle command", throttle, MAX_THROTTLE)
        brake = _check("brake command", brake, MAX_BRAKE)
        self.throttle_target, self.brake_target = throttle, brake
        self.held = False

    def step(self) -> Reading:
        """Advance 1/10 s (nothing moves while held); return the (delayed) reading."""
        if not self.held:
            if self.brake_lag:
                self.brake, self.brake_speed = lagged_pedal(
                    self.brake, self.brake_speed, self.brake_target, MAX_BRAKE
                )
            else:
                self.brake = self.brake_target
            if self.throttle_lag:
                self.throttle, self.throttle_speed = lagged_pedal(
                    self.throttle, self.throttle_speed, self.throttle_target, MAX_THROTTLE
                )
            else:
                self.throttle = self.throttle_target
            self.velocity = next_velocity(self.velocity, self.throttle, self.brake)
        self._readings.append(self.current())
        return self._readings[0]

    def current(self) -> Reading:
        """Return the car's true state now (no sensor delay)."""
        return Reading(self.velocity, self.throttle, self.brake)

    def reading(self) -> Reading:
        """Return what the sensors report now (``sensor_delay`` steps old)."""
        return self._readings[0]


#: How far outside its range a value may be and still be taken (then clipped): a float32
#: message carries 0.4 as 0.4000000059604645.
TOLERANCE = 1e-6


def _check(name: str, value: float, maximum: float) -> float:
    """Return ``value`` clipped to [0, maximum].

    Raises:
        ValueError: if it is not finite or lies more than TOLERANCE outside the range.
    """
    if not (math.isfinite(value) and -TOLERANCE <= value <= maximum + TOLERANCE):
        raise ValueError(f"{name} must be a number in [0, {maximum:g}], got {value}")
    return min(max(float(value), 0.0), maximum)
