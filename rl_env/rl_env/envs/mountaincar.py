"""Mountain Car (Sutton and Barto), as in the TEXPLORE release.

State ``[position, velocity]`` with position in ``[-1.2, 0.6]`` and velocity in
``[-0.07, 0.07]``. Actions: 0 reverse, 1 coast, 2 forward (a push of ``action - 1``).
The goal is the top of the right hill, ``position >= 0.6``.
"""

from __future__ import annotations

import math

import numpy as np

from rl_common import EnvDescription, Environment, Experience
from rl_common.seeding import SeedLike
from rl_env.envs.delay import DelayLine

MIN_POS, MAX_POS = -1.2, 0.6
MAX_VEL = 0.07
GOAL = MAX_POS
REVERSE, COAST, FORWARD = 0, 1, 2
#: Velocity gained per step from a push of 1.
POWER = 0.001
#: Strength of the hill's slope term ``-GRAVITY * cos(3 * position)``.
GRAVITY = 0.0025
#: Half-width of the uniform noise added to the push when stochastic.
PUSH_NOISE = 0.5

class MountainCar(Environment):
    """An under-powered car that must rock back and forth to climb out of a valley.

    Dynamics per step, with ``u = action - 1``: ``velocity += 0.001 u - 0.0025 cos(3
    position)`` clipped to +-0.07, then ``position += velocity`` (the new velocity) clipped
    to [-1.2, 0.6]; running into the left wall stops the car. Rewards: -1 per step, 0 for
    the step whose observed state is at the goal, which ends the episode. Stochastic: the
    push gets uniform noise in [-0.5, 0.5] and episodes start at a uniformly random state;
    deterministic episodes start at ``(0, 0)``.

    With ``delay = d`` the car moves as usual but the agent observes the state from ``d``
    steps ago; reward and termination follow the observed state, so the agent sees the
    undelayed task's stream of states, rewards and terminals ``d`` steps late.

    Args:
        delay: steps (>= 0) by which observations lag the true state.
        stochastic: noisy pushes and random start states (the release's default).
        seed: seed of the one random stream (start states, noise, seed experiences).
    """

    def __init__(self, *, delay: int = 0, stochastic: bool = True, seed: SeedLike = None) -> None:
        if delay < 0:
            raise ValueError(f"delay must be >= 0, got {delay}")
        options = [f"delay {delay}"] if delay else []
        if not stochastic:
            options.append("deterministic")
        super().__init__(
            EnvDescription(
                num_actions=3,
                min_state=np.array([MIN_POS, -MAX_VEL]),
                max_state=np.array([MAX_POS, MAX_VEL]),
                max_reward=0.0,
                reward_range=1.0,
                episodic=True,
                stochastic=stochastic,
                title="Mountain Car" + (f" ({', '.join(options)})" if options else ""),
            ),
            seed=seed,
        )
        self.delay = delay
        self.pos = self.vel = 0.0
        self._observed: DelayLine[tuple[float, float]] = DelayLine(delay)
        self.reset()

    def sensation(self) -> np.ndarray:
        """Return the observed ``[position, velocity]`` (``delay`` steps old)."""
        return np.array(self._observed.oldest, dtype=np.float64)

    def terminal(self) -> bool:
        """Return True once the observed position has reached the goal."""
        return self._observed.oldest[0] >= GOAL

    def reset(self) -> None:
        """Start at a uniformly random state if stochastic, else at ``(0, 0)``."""
        if self.stochastic:
            self.pos = float(self.rng.uniform(MIN_POS, 0.59))
            self.vel = float(self.rng.uniform(-MAX_VEL, MAX_VEL))
        else:
            self.pos = self.vel = 0.0
        self._observed.fill((self.pos, self.vel))

    @staticmethod
    def transition(
        pos: float, vel: float, action: int, noise: float = 0.0
    ) -> tuple[float, float]:
        """Return ``(position, velocity)`` after ``action`` from ``(pos, vel)``.

        ``noise`` is added to the push ``action - 1``; the car itself is not moved.
        """
        push = action - 1.0 + noise
        vel = min(max(vel + POWER * push - GRAVITY * math.cos(3.0 * pos), -MAX_VEL), MAX_VEL)
        pos += vel
        if pos < MIN_POS:
            pos = MIN_POS
            vel = max(vel, 0.0)
        return min(pos, MAX_POS), vel

    def _apply(self, action: int) -> float:
        noise = float(self.rng.uniform(-PUSH_NOISE, PUSH_NOISE)) if self.stochastic else 0.0
        self.pos, self.vel = self.transition(self.pos, self.vel, action, noise)
        self._observed.push((self.pos, self.vel))
        return 0.0 if self.terminal() else -1.0

    def seed_experiences(self) -> list[Experience]:
        """Return 4 undelayed transitions: one reaching the goal, one random one per action.

        The goal seed is forward from ``(0.58, 0.03)``; the others start at uniformly random
        states (drawn from ``self.rng``). Each shows the noise-free outcome (the push noise
        has zero mean); the car is left where it is.
        """
        starts = [((0.58, 0.03), FORWARD)]
        for action in range(self.num_actions):
            state = (self.rng.uniform(MIN_POS, MAX_POS), self.rng.uniform(-MAX_VEL, MAX_VEL))
            starts.append(((float(state[0]), float(state[1])), action))
        seeds = []
        for (pos, vel), action in starts:
            new_pos, new_vel = self.transition(pos, vel, action)
            done = new_pos >= GOAL
            seeds.append(
                Experience([pos, vel], action, 0.0 if done else -1.0, [new_pos, new_vel], done)
            )
        return seeds
