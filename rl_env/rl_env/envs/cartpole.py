"""Cart-Pole balancing (Barto, Sutton and Anderson 1983), as in the TEXPLORE release.

State ``[x, x_dot, theta, theta_dot]``: cart position (m), cart velocity (m/s), pole angle
from upright (rad) and pole angular velocity (rad/s). Actions: 0 push left, 1 push right,
each with a 10 N force. The episode fails when ``|theta| > 12 deg`` or ``|x| > 2.4 m``.
"""

from __future__ import annotations

import math

import numpy as np

from rl_common import EnvDescription, Environment, Experience
from rl_common.seeding import SeedLike

LEFT, RIGHT = 0, 1
GRAVITY = 9.8
CART_MASS = 1.0
POLE_MASS = 0.1
TOTAL_MASS = CART_MASS + POLE_MASS
#: Half the pole's length (m).
HALF_LENGTH = 0.5
POLE_MOMENT = POLE_MASS * HALF_LENGTH
FORCE = 10.0
#: Seconds per Euler step.
TAU = 0.02
MAX_X = 2.4
MAX_THETA = math.radians(12.0)
#: Cart and pole speeds are clipped to these.
MAX_X_DOT = 3.0
MAX_THETA_DOT = math.pi
#: A failing step can carry the pole at most ``TAU * MAX_THETA_DOT`` past ``MAX_THETA``.
THETA_RANGE = MAX_THETA + TAU * MAX_THETA_DOT

#: The release's four seed state-actions (two of them end in failure).
SEED_STARTS = (
    ((-2.4, -0.1, 0.0, 0.0), LEFT),
    ((2.4, 0.2, 0.1, 0.2), RIGHT),
    ((0.4, 0.3, 0.2, 0.3), LEFT),
    ((-0.3, 0.05, -0.2, -0.4), RIGHT),
)


def failed(state: np.ndarray) -> bool:
    """Return True if the pole has fallen past 12 degrees or the cart left the track."""
    return abs(state[2]) > MAX_THETA or abs(state[0]) > MAX_X


class CartPole(Environment):
    """Keep a pole balanced on a cart by pushing the cart left or right.

    Dynamics: the classic equations of motion, integrated with one Euler step of 0.02 s
    (positions advance with the velocities from before the step); the cart speed is then
    clipped to +-3 m/s and the pole's to +-pi rad/s. Rewards: +1 per step, 0 for the step
    that fails, which ends the episode. Stochastic: the force gets uniform noise in [-5, 5]
    N and episodes start at a random state (``x, x_dot`` in +-0.5, ``theta, theta_dot`` in
    +-0.0625); deterministic episodes start at rest, upright, at the centre.

    Args:
        stochastic: noisy forces and random start states (the release's default).
        seed: seed of the one random stream (start states and noise).
    """

    def __init__(self, *, stochastic: bool = True, seed: SeedLike = None) -> None:
        super().__init__(
            EnvDescription(
                num_actions=2,
                min_state=np.array([-2.5, -MAX_X_DOT, -THETA_RANGE, -MAX_THETA_DOT]),
                max_state=np.array([2.5, MAX_X_DOT, THETA_RANGE, MAX_THETA_DOT]),
                max_reward=1.0,
                reward_range=1.0,
                episodic=True,
                stochastic=stochastic,
                title="Cart-Pole" + ("" if stochastic else " (deterministic)"),
            ),
            seed=seed,
        )
        self.state = np.zeros(4)
        self.reset()

    def sensation(self) -> np.ndarray:
        """Return ``[x, x_dot, theta, theta_dot]``."""
        return self.state.copy()

    def terminal(self) -> bool:
        """Return True once the pole has fallen or the cart has left the track."""
        return failed(self.state)

    def reset(self) -> None:
        """Start at a small random state if stochastic, else at rest at the origin."""
        if self.stochastic:
            half = np.array([0.5, 0.5, 0.0625, 0.0625])
            self.state = self.rng.uniform(-half, half)
        else:
            self.state = np.zeros(4)

    @staticmethod
    def transition(state: np.ndarray, action: int, noise: float = 0.0) -> np.ndarray:
        """Return the state 0.02 s after pushing in direction ``action`` from ``state``.

        ``noise`` (N) is added to the 10 N force; the cart itself is not moved.
        """
        force = (FORCE if action == RIGHT else -FORCE) + noise
        x, x_dot, theta, theta_dot = (float(v) for v in state)
        cos, sin = math.cos(theta), math.sin(theta)
        temp = (force + POLE_MOMENT * theta_dot * theta_dot * sin) / TOTAL_MASS
        theta_acc = (GRAVITY * sin - cos * temp) / (
            HALF_LENGTH * (4.0 / 3.0 - POLE_MASS * cos * cos / TOTAL_MASS)
        )
        x_acc = temp - POLE_MOMENT * theta_acc * cos / TOTAL_MASS
        x += TAU * x_dot
        theta += TAU * theta_dot
        x_dot = min(max(x_dot + TAU * x_acc, -MAX_X_DOT), MAX_X_DOT)
        theta_dot = min(max(theta_dot + TAU * theta_acc, -MAX_THETA_DOT), MAX_THETA_DOT)
        return np.array([x, x_dot, theta, theta_dot])

    def _apply(self, action: int) -> float:
        noise = FORCE * float(self.rng.uniform(-0.5, 0.5)) if self.stochastic else 0.0
        self.state = self.transition(self.state, action, noise)
        return 0.0 if self.terminal() else 1.0

    def seed_experiences(self) -> list[Experience]:
        """Return the release's 4 seed transitions (near or at failure on both sides).

        Each shows the noise-free outcome, the mean of the noisy one (the accelerations are
        linear in the force); the cart is left where it is.
        """
        seeds = []
        for start, action in SEED_STARTS:
            state = np.array(start)
            after = self.transition(state, action)
            done = failed(after)
            seeds.append(Experience(state, action, 0.0 if done else 1.0, after, done))
        return seeds
