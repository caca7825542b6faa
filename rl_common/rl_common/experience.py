"""Plain data exchanged between environments and agents."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Most actions a description may have. Agents keep values per state and action (8 bytes
#: each: 512 KB per state at this limit) and the planners per node and action; the
#: release's domains have at most 8 actions, the Atari games of Gymnasium 18.
MAX_ACTIONS = 65_536


def check_num_actions(num_actions: int) -> int:
    """Return ``num_actions`` as an int if it is in ``[1, MAX_ACTIONS]``.

    Raises:
        ValueError: otherwise, with the limit.
    """
    if not 1 <= int(num_actions) <= MAX_ACTIONS:
        raise ValueError(f"num_actions must be in [1, {MAX_ACTIONS}], got {num_actions}")
    return int(num_actions)


def as_state(values: object, name: str = "state") -> np.ndarray:
    """Return ``values`` as a 1-D float64 array, rejecting NaN and infinities.

    Raises:
        ValueError: if the values are not a flat sequence of finite numbers.
    """
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a sequence of numbers: {exc}") from None
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Experience:
    """One transition (s, a, r, s', terminal).

    Attributes:
        state: features before the action (1-D float64).
        action: index of the action taken.
        reward: reward received for the action.
        next_state: features after the action (same length as ``state``).
        terminal: True if ``next_state`` ends the episode.
    """

    state: np.ndarray
    action: int
    reward: float
    next_state: np.ndarray
    terminal: bool

    def __post_init__(self) -> None:
        state = as_state(self.state, "state")
        next_state = as_state(self.next_state, "next_state")
        if state.shape != next_state.shape:
            raise ValueError(
                f"state and next_state differ in length: {state.size} vs {next_state.size}"
            )
        if not np.isfinite(self.reward):
            raise ValueError(f"reward must be finite, got {self.reward}")
        object.__setattr__(self, "state", state)
        object.__setattr__(self, "next_state", next_state)
        object.__setattr__(self, "action", int(self.action))
        object.__setattr__(self, "reward", float(self.reward))
        object.__setattr__(self, "terminal", bool(self.terminal))


@dataclass(frozen=True)
class EnvDescription:
    """What an agent is told about its environment (the RLEnvDescription message).

    Attributes:
        num_actions: number of discrete actions, valid actions are ``0 .. num_actions - 1``
            (at most :data:`MAX_ACTIONS`).
        min_state: minimum of each state feature (at least one feature).
        max_state: maximum of each state feature (same length as ``min_state``).
        max_reward: largest one-step reward.
        reward_range: largest minus smallest one-step reward (>= 0).
        episodic: True if the task has terminal states.
        stochastic: True if transitions or rewards are random.
        title: human-readable name.
    """

    num_actions: int
    min_state: np.ndarray
    max_state: np.ndarray
    max_reward: float
    reward_range: float
    episodic: bool
    stochastic: bool
    title: str = field(default="")

    def __post_init__(self) -> None:
        num_actions = check_num_actions(self.num_actions)
        lo = as_state(self.min_state, "min_state")
        hi = as_state(self.max_state, "max_state")
        if lo.shape != hi.shape:
            raise ValueError(f"min_state and max_state differ in length: {lo.size} vs {hi.size}")
        if lo.size == 0:
            raise ValueError("min_state and max_state must describe at least one feature")
        if np.any(lo > hi):
            raise ValueError(f"min_state exceeds max_state: {lo.tolist()} > {hi.tolist()}")
        if not (np.isfinite(self.max_reward) and np.isfinite(self.reward_range)):
            raise ValueError("max_reward and reward_range must be finite")
        if self.reward_range < 0:
            raise ValueError(f"reward_range must be >= 0, got {self.reward_range}")
        object.__setattr__(self, "min_state", lo)
        object.__setattr__(self, "max_state", hi)
        object.__setattr__(self, "num_actions", num_actions)
        object.__setattr__(self, "max_reward", float(self.max_reward))
        object.__setattr__(self, "reward_range", float(self.reward_range))
        object.__setattr__(self, "episodic", bool(self.episodic))
        object.__setattr__(self, "stochastic", bool(self.stochastic))
        object.__setattr__(self, "title", str(self.title))

    @property
    def num_states(self) -> int:
        """Number of state features."""
        return int(self.min_state.size)

    @property
    def min_reward(self) -> float:
        """Smallest one-step reward."""
        return self.max_reward - self.reward_range
