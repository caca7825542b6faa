"""The near-optimal reference level of the car task, from rl_env's car velocity domain.

The controller is written by hand and knows the true dynamics: at each step it tries each
of the 5 actions on a copy of the domain, holds the pedals for ``horizon - 1`` more steps
(action 0), and takes the action whose ``horizon`` rewards sum highest. Over 10 s from
2 to 5 m/s with both pedals released at the start (as the car interface starts its
episodes) it scores -223.3, deterministically, with or without the brake lag.
"""

from __future__ import annotations

import copy

from rl_env.envs.carvelocity import NOTHING, CarVelocity

#: Steps per episode (10 s at 10 Hz).
EPISODE_STEPS = 100


def lookahead_action(car: CarVelocity, horizon: int = 3) -> int:
    """Return the action whose ``horizon``-step outcome (that action, then nothing) pays most."""
    best_value, best_action = -float("inf"), NOTHING
    for action in range(car.num_actions):
        sim = copy.deepcopy(car)
        value = sim.apply(action) + sum(sim.apply(NOTHING) for _ in range(horizon - 1))
        if value > best_value:
            best_value, best_action = value, action
    return best_action


def reference_reward(
    start: float = 2.0, target: float = 5.0, *, lag: bool = True, horizon: int = 3,
    steps: int = EPISODE_STEPS,
) -> float:
    """Return the lookahead controller's reward for one episode, pedals released at the start.

    The domain draws a random start throttle; episodes are redrawn (seeded, so the result
    is the same every time) until one starts with the throttle at 0.
    """
    car = CarVelocity(start=start, target=target, lag=lag, seed=0)
    while car.throttle_target != 0.0:
        car.reset()
    return sum(car.apply(lookahead_action(car, horizon)) for _ in range(steps))
