"""Gymnasium, both ways.

- :class:`TexploreGymEnv` makes every registered domain a ``gymnasium.Env``; importing
  this module registers them as ``rl_env/<Name>-v0`` (``gymnasium.make("rl_env/Taxi-v0")``).
- :class:`GymEnvironment` makes a Gymnasium environment with a discrete action space and a
  Box or Discrete observation space an :class:`rl_common.Environment`, so the env node and
  the agents can use it (``-p gym_id:=CartPole-v1``).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from rl_common import EnvDescription, Environment
from rl_common.seeding import SeedLike, make_rng
from rl_env import registry

#: Gymnasium ids, by registry name.
GYM_IDS: dict[str, str] = {}


class TexploreGymEnv(gymnasium.Env):
    """A registered domain as a ``gymnasium.Env``.

    Observations are the domain's state vector (float64) in a Box of its feature ranges;
    actions a Discrete of its actions. ``terminated`` is the domain's terminal flag;
    non-episodic domains never terminate, and only a time limit truncates them.

    Args:
        name: registry name (``taxi``, ``fuelworld``, ...).
        **options: the domain's options except ``seed`` (seed through ``reset(seed=...)``).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, name: str, **options: Any) -> None:
        if "seed" in options:
            raise ValueError("seed a Gymnasium environment with reset(seed=...)")
        self.domain = registry.make(name, **options)
        desc = self.domain.description
        self.observation_space = spaces.Box(desc.min_state, desc.max_state, dtype=np.float64)
        self.action_space = spaces.Discrete(desc.num_actions)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; with ``seed``, first restart the one random stream from it.

        Returns:
            ``(observation, info)``; info is empty.
        """
        super().reset(seed=seed)
        self.domain.reseed(self.np_random)
        self.domain.reset()
        return self.domain.sensation(), {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action``.

        Returns:
            ``(observation, reward, terminated, truncated, info)``; truncated is always
            False here (a TimeLimit wrapper truncates); info is empty.

        Raises:
            rl_common.InvalidActionError: if the action is out of range or the episode
                has terminated.
        """
        reward = self.domain.apply(int(action))
        return self.domain.sensation(), reward, self.domain.terminal(), False, {}


def register_all() -> None:
    """Register every registry domain with Gymnasium as ``rl_env/<Name>-v0`` (idempotent)."""
    for name, spec in registry.ENVIRONMENTS.items():
        gym_id = f"rl_env/{spec.gym_name}-v0"
        GYM_IDS[name] = gym_id
        if gym_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=gym_id,
            entry_point="rl_env.gym_adapters:TexploreGymEnv",
            kwargs={"name": name},
            max_episode_steps=spec.max_steps,
            nondeterministic=False,
        )


class GymEnvironment(Environment):
    """A Gymnasium environment behind the :class:`rl_common.Environment` interface.

    The action space must be Discrete; the observation space a 1-D Box or a Discrete
    (then the state is ``[observation]``). Gymnasium does not state reward ranges,
    stochasticity, or finite bounds for every feature, so they are arguments; an infinite
    Box bound becomes ``+-unbounded`` (agents that discretise the state need real bounds:
    pass ``min_state``/``max_state``). Gymnasium's ``terminated`` and ``truncated`` both end
    the episode (``terminal()``); ``truncated()`` tells a time limit's cut (CartPole-v1's
    500 steps, FrozenLake's 100) apart, so that agents do not learn it as terminal.

    Args:
        gym_id: a Gymnasium id, for example ``CartPole-v1``.
        max_reward: largest one-step reward.
        reward_range: largest minus smallest one-step reward.
        stochastic: whether the environment is random.
        min_state: lower bound per feature, overriding the space's (None keeps it).
        max_state: upper bound per feature, overriding the space's.
        unbounded: stand-in for an infinite bound.
        seed: seed of the first reset (later resets continue the environment's stream).

    Raises:
        ValueError: for an unsupported space or bounds of the wrong length.
    """

    def __init__(
        self,
        gym_id: str,
        *,
        max_reward: float = 1.0,
        reward_range: float = 1.0,
        stochastic: bool = True,
        min_state: list[float] | None = None,
        max_state: list[float] | None = None,
        unbounded: float = 1e6,
        seed: SeedLike = None,
    ) -> None:
        try:
            self.gym_env = gymnasium.make(gym_id)
        except gymnasium.error.Error as exc:
            raise ValueError(f"cannot make Gymnasium environment {gym_id!r}: {exc}") from None
        act, obs = self.gym_env.action_space, self.gym_env.observation_space
        if not isinstance(act, spaces.Discrete):
            raise ValueError(f"{gym_id}: the action space must be Discrete, not {act}")
        if isinstance(obs, spaces.Discrete):
            lo = np.array([obs.start], dtype=np.float64)
            hi = np.array([obs.start + obs.n - 1], dtype=np.float64)
        elif isinstance(obs, spaces.Box) and len(obs.shape) == 1:
            lo = np.clip(obs.low.astype(np.float64), -unbounded, unbounded)
            hi = np.clip(obs.high.astype(np.float64), -unbounded, unbounded)
        else:
            raise ValueError(f"{gym_id}: the observation space must be Discrete or a 1-D Box")
        for bound, given in ((lo, min_state), (hi, max_state)):
            if given is not None:
                if len(given) != lo.size:
                    raise ValueError(f"{gym_id}: bounds need {lo.size} values, got {len(given)}")
                bound[:] = given
        self._discrete_obs = isinstance(obs, spaces.Discrete)
        self._action_start = int(act.start)
        super().__init__(
            EnvDescription(
                num_actions=int(act.n),
                min_state=lo,
                max_state=hi,
                max_reward=max_reward,
                reward_range=reward_range,
                episodic=True,
                stochastic=stochastic,
                title=f"Gymnasium {gym_id}",
            ),
            seed=seed,
        )
        self._first_seed: int | None = int(self.rng.integers(2**31))
        self._done = False
        self._truncated = False
        self._obs = np.zeros(lo.size)
        self.reset()

    def _observe(self, obs: Any) -> np.ndarray:
        if self._discrete_obs:
            return np.array([float(obs)])
        return np.asarray(obs, dtype=np.float64).copy()

    def sensation(self) -> np.ndarray:
        """Return the last observation as a float64 vector."""
        return self._obs.copy()

    def _apply(self, action: int) -> float:
        obs, reward, terminated, truncated, _ = self.gym_env.step(action + self._action_start)
        self._obs = self._observe(obs)
        self._done = bool(terminated or truncated)
        self._truncated = bool(truncated and not terminated)
        return float(reward)

    def terminal(self) -> bool:
        """Return True once the episode terminated or was truncated."""
        return self._done

    def truncated(self) -> bool:
        """Return True if the episode was truncated (a time limit) without terminating."""
        return self._truncated

    def reset(self) -> None:
        """Reset the Gymnasium environment (seeded from ``self.rng`` the first time)."""
        obs, _ = self.gym_env.reset(seed=self._first_seed)
        self._first_seed = None
        self._obs = self._observe(obs)
        self._done = False
        self._truncated = False

    def reseed(self, seed: SeedLike) -> None:
        """Restart the random stream; the next reset seeds the Gymnasium environment anew."""
        self.rng = make_rng(seed)
        self._first_seed = int(self.rng.integers(2**31))


register_all()
