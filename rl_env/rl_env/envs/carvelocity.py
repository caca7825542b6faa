"""Velocity control of an autonomous car (Hester, Quinlan and Stone 2012), simulated.

State ``[target_velocity, velocity, throttle_target, brake_target]``: velocities in m/s
(0-12), the commanded throttle position (0-0.4) and brake position (0-1). The pedals' actual
positions are hidden. Actions: 0 nothing, 1 throttle up, 2 throttle down, 3 brake up,
4 brake down; each step moves one pedal's target by 0.1 and sets the other's to 0.
The simulation runs at 10 Hz.
"""

from __future__ import annotations

import numpy as np

from rl_common import EnvDescription, Environment, Experience
from rl_common.seeding import SeedLike

NOTHING, THROTTLE_UP, THROTTLE_DOWN, BRAKE_UP, BRAKE_DOWN = range(5)
#: Pedal targets are whole numbers of tenths (``level / LEVELS``): throttle 0-4, brake 0-10.
LEVELS = 10
MAX_THROTTLE_LEVEL, MAX_BRAKE_LEVEL = 4, 10
MAX_THROTTLE, MAX_BRAKE = 0.4, 1.0
MAX_VEL = 12.0
#: Start and target velocities of ``random_velocities`` are integers 0 .. MAX_RANDOM_VEL.
MAX_RANDOM_VEL = 11
HZ = 10.0
G = 9.81
DRAG = 0.01
#: The speed (m/s) at which the idling engine balances the drag.
IDLE_SPEED = 3.1
#: With ``lag`` the brake's speed relaxes towards ``BRAKE_GAIN * (target - position)`` at
#: rate ``BRAKE_GAIN / HZ`` per step.
BRAKE_GAIN = 3.0
NUM_SEEDS = 25


def acceleration(velocity: float, throttle: float, brake: float) -> float:
    """Return the car's acceleration (m/s^2) at ``velocity`` with the given pedal positions."""
    return DRAG * (IDLE_SPEED * IDLE_SPEED - velocity * velocity) + G * (throttle - brake)


def next_velocity(velocity: float, throttle: float, brake: float) -> float:
    """Return the velocity one step (1/HZ s) later, clipped to [0, MAX_VEL]."""
    accel = acceleration(velocity, throttle, brake)
    return min(max(velocity + accel / HZ, 0.0), MAX_VEL)


def lagged_pedal(
    position: float, speed: float, target: float, maximum: float
) -> tuple[float, float]:
    """Move a lagging pedal one step towards ``target`` (the release's brake actuator).

    Returns:
        ``(position, speed)`` one step later: the position moves by the old speed / HZ,
        clipped to [0, maximum]; the speed relaxes towards ``BRAKE_GAIN * (target -
        position)`` at rate ``BRAKE_GAIN / HZ``.
    """
    moved = speed / HZ
    speed += (BRAKE_GAIN * (target - position) - speed) * BRAKE_GAIN / HZ
    return min(max(position + moved, 0.0), maximum), speed


def pedal_levels(action: int, throttle_level: int, brake_level: int) -> tuple[int, int]:
    """Return the pedal target levels (tenths) after ``action``.

    Throttle up/down and brake up/down move that pedal's level by one, within 0 ..
    MAX_THROTTLE_LEVEL or 0 .. MAX_BRAKE_LEVEL, and set the other pedal's level to 0;
    NOTHING keeps both.

    Returns:
        ``(throttle_level, brake_level)``.

    Raises:
        ValueError: if ``action`` is not one of the five actions.
    """
    if action in (THROTTLE_UP, THROTTLE_DOWN):
        step = 1 if action == THROTTLE_UP else -1
        return min(max(throttle_level + step, 0), MAX_THROTTLE_LEVEL), 0
    if action in (BRAKE_UP, BRAKE_DOWN):
        step = 1 if action == BRAKE_UP else -1
        return 0, min(max(brake_level + step, 0), MAX_BRAKE_LEVEL)
    if action == NOTHING:
        return throttle_level, brake_level
    raise ValueError(f"action must be 0-4, got {action}")


class CarVelocity(Environment):
    """Drive the car at a target velocity by moving the pedal targets; never terminal.

    Each step first pays ``-10 |velocity - target|`` for the state the action is taken in,
    then moves the pedals towards their targets (the throttle at once; the brake at once,
    or with ``lag`` as a second-order actuator), then updates ``velocity +=
    acceleration / 10`` clipped to [0, 12], where ``acceleration = 0.01 (3.1^2 - v^2) +
    9.81 (throttle - brake)``; the action changes the pedal targets last, so it acts on the
    car from the next step on. Episodes start with a random throttle target in {0, 0.1,
    .., 0.4}, no brake and the pedals at their targets.

    The dynamics are deterministic: ``stochastic`` only sets the description's flag, as
    the release's ``--deterministic`` did for this domain.

    Args:
        start: start velocity (m/s, an integer 0-12) unless ``random_velocities``.
        target: target velocity (m/s, an integer 0-12) unless ``random_velocities``.
        random_velocities: draw start and target velocity, integers 0-11, each episode.
        lag: model the brake actuator's lag.
        stochastic: the description's stochastic flag (the release's default True).
        seed: seed of the one random stream (start states and seed experiences).
    """

    def __init__(
        self,
        *,
        start: int = 2,
        target: int = 7,
        random_velocities: bool = False,
        lag: bool = False,
        stochastic: bool = True,
        seed: SeedLike = None,
    ) -> None:
        for name, value in (("start", start), ("target", target)):
            if not 0 <= value <= MAX_VEL:
                raise ValueError(f"{name} velocity must be in [0, {MAX_VEL:g}], got {value}")
        task = "random velocities" if random_velocities else f"{start:g} to {target:g} m/s"
        super().__init__(
            EnvDescription(
                num_actions=5,
                min_state=np.zeros(4),
                max_state=np.array([MAX_VEL, MAX_VEL, MAX_THROTTLE, MAX_BRAKE]),
                max_reward=0.0,
                reward_range=10.0 * MAX_VEL,
                episodic=False,
                stochastic=stochastic,
                title=f"Car Velocity {task}" + (", brake lag" if lag else ""),
            ),
            seed=seed,
        )
        self.start = float(start)
        self.target_start = float(target)
        self.random_velocities = random_velocities
        self.lag = lag
        self.target = self.velocity = 0.0
        self.throttle_level = self.brake_level = 0
        self.throttle = self.brake = self.brake_speed = 0.0
        self.reset()

    @property
    def planner_bins(self) -> tuple[int, ...]:
        """Bins per state feature the release's runner gave its planner for this task."""
        return (12, 48, 4, 10) if self.random_velocities else (12, 120, 4, 10)

    @property
    def throttle_target(self) -> float:
        """Commanded throttle position (0-0.4)."""
        return self.throttle_level / LEVELS

    @property
    def brake_target(self) -> float:
        """Commanded brake position (0-1)."""
        return self.brake_level / LEVELS

    def sensation(self) -> np.ndarray:
        """Return ``[target_velocity, velocity, throttle_target, brake_target]``."""
        return np.array(
            [self.target, self.velocity, self.throttle_target, self.brake_target],
            dtype=np.float64,
        )

    def terminal(self) -> bool:
        """Return False: episodes are cut by the runner (100 steps, 10 s, in the release)."""
        return False

    def reset(self) -> None:
        """Set the velocities and a random throttle target; the pedals rest at their targets."""
        if self.random_velocities:
            self.target = float(self.rng.integers(MAX_RANDOM_VEL + 1))
            self.velocity = float(self.rng.integers(MAX_RANDOM_VEL + 1))
        else:
            self.target, self.velocity = self.target_start, self.start
        self._place(int(self.rng.integers(MAX_THROTTLE_LEVEL + 1)), 0)

    def _place(self, throttle_level: int, brake_level: int) -> None:
        """Set the pedal targets and put the pedals at rest on them."""
        self.throttle_level, self.brake_level = throttle_level, brake_level
        self.throttle, self.brake = self.throttle_target, self.brake_target
        self.brake_speed = 0.0

    def _apply(self, action: int) -> float:
        reward = -10.0 * abs(self.velocity - self.target)
        if self.lag:
            self.brake, self.brake_speed = lagged_pedal(
                self.brake, self.brake_speed, self.brake_target, MAX_BRAKE
            )
        else:
            self.brake = self.brake_target
        self.throttle = self.throttle_target
        self.velocity = next_velocity(self.velocity, self.throttle, self.brake)
        self.throttle_level, self.brake_level = pedal_levels(
            action, self.throttle_level, self.brake_level
        )
        return reward

    def seed_experiences(self) -> list[Experience]:
        """Return 25 transitions from random states, cycling through the 5 actions.

        Each starts at a uniform velocity in [0, 11) with either a random throttle target
        (0-0.4) or a random brake target (0-0.9), the pedals at rest on their targets, and
        the task's target velocity (a random integer 0-11 per seed for
        ``random_velocities``). Uses ``self.rng`` but leaves the car as it was.
        """
        saved = (self.target, self.velocity, self.throttle_level, self.brake_level,
                 self.throttle, self.brake, self.brake_speed)
        seeds = []
        for i in range(NUM_SEEDS):
            if self.random_velocities:
                self.target = float(self.rng.integers(MAX_RANDOM_VEL + 1))
            else:
                self.target = self.target_start
            self.velocity = float(self.rng.uniform(0.0, float(MAX_RANDOM_VEL)))
            if self.rng.random() < 0.5:
                self._place(int(self.rng.integers(MAX_THROTTLE_LEVEL + 1)), 0)
            else:
                self._place(0, int(self.rng.integers(MAX_BRAKE_LEVEL)))
            state = self.sensation()
            action = i % self.num_actions
            reward = self._apply(action)
            seeds.append(Experience(state, action, reward, self.sensation(), False))
        (self.target, self.velocity, self.throttle_level, self.brake_level,
         self.throttle, self.brake, self.brake_speed) = saved
        return seeds
