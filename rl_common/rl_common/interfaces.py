"""The typed interfaces every environment and agent implements.

Modelled on Gymnasium's ``core.py``: small abstract classes whose docstrings define every
return value. Environments follow the original TEXPLORE interface (``sensation``/``apply``/
``terminal``/``reset``) rather than Gymnasium's ``step``; ``rl_env`` adapts both ways.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

import numpy as np

from rl_common.experience import EnvDescription, Experience
from rl_common.seeding import SeedLike, make_rng


class InvalidActionError(ValueError):
    """An action that the environment cannot apply (out of range, or after a terminal state)."""


def check_action(action: object, num_actions: int) -> int:
    """Return ``action`` as an int in ``[0, num_actions)``.

    Raises:
        InvalidActionError: if ``action`` is not an integer or is out of range.
    """
    if isinstance(action, bool) or not isinstance(action, (int, np.integer)):
        raise InvalidActionError(f"action must be an int, not {type(action).__name__}")
    if not 0 <= action < num_actions:
        raise InvalidActionError(f"action {action} is out of range [0, {num_actions})")
    return int(action)


class Environment(ABC):
    """A reinforcement-learning task with discrete actions and a vector state.

    Subclasses pass their :class:`EnvDescription` to ``__init__`` and implement
    :meth:`sensation`, :meth:`_apply`, :meth:`terminal` and :meth:`reset`. All randomness
    comes from ``self.rng``, one ``numpy.random.Generator`` made from the ``seed`` argument.
    """

    def __init__(self, description: EnvDescription, *, seed: SeedLike = None) -> None:
        self.description = description
        self.rng = make_rng(seed)

    @property
    def num_actions(self) -> int:
        """Number of discrete actions."""
        return self.description.num_actions

    @property
    def min_state(self) -> np.ndarray:
        """Minimum of each state feature."""
        return self.description.min_state

    @property
    def max_state(self) -> np.ndarray:
        """Maximum of each state feature."""
        return self.description.max_state

    @property
    def min_reward(self) -> float:
        """Smallest one-step reward."""
        return self.description.min_reward

    @property
    def max_reward(self) -> float:
        """Largest one-step reward."""
        return self.description.max_reward

    @property
    def episodic(self) -> bool:
        """True if the task has terminal states."""
        return self.description.episodic

    @property
    def stochastic(self) -> bool:
        """True if transitions or rewards are random."""
        return self.description.stochastic

    @abstractmethod
    def sensation(self) -> np.ndarray:
        """Return the current state as a new 1-D float64 array of ``num_states`` features."""

    def apply(self, action: int) -> float:
        """Apply ``action`` and return its reward.

        Raises:
            InvalidActionError: if the action is out of range or the episode has ended
                (``terminal()`` is True); the environment is left unchanged.
        """
        action = check_action(action, self.num_actions)
        if self.terminal():
            raise InvalidActionError("the episode has ended: call reset() before acting")
        return float(self._apply(action))

    @abstractmethod
    def _apply(self, action: int) -> float:
        """Apply a valid ``action`` in a non-terminal state and return its reward."""

    @abstractmethod
    def terminal(self) -> bool:
        """Return True if the episode has ended (always False if not episodic).

        It ended in a terminal state, or, when :meth:`truncated` is True, was cut by a
        time limit in a state that is not terminal.
        """

    def truncated(self) -> bool:
        """Return True if a time limit ended the episode in a non-terminal state.

        ``terminal()`` is then True as well; learners must not treat the state as terminal
        (the episode could have gone on). False by default: only environments with their
        own time limit (Gymnasium's) truncate.
        """
        return False

    @abstractmethod
    def reset(self) -> None:
        """Start a new episode from a start state (random if the domain is stochastic)."""

    def seed_experiences(self) -> list[Experience]:
        """Return the experiences given to an agent before learning starts (none by default)."""
        return []

    @property
    def planner_bins(self) -> tuple[int, ...]:
        """Return the grid steps per feature the release's runner planned this domain on.

        Empty (the default) for domains it planned on exact states; the car tasks override
        it. The experiment runner gives this grid to model-based agents that set neither
        ``nstates`` nor ``bins``.
        """
        return ()

    def reseed(self, seed: SeedLike) -> None:
        """Replace the random stream; the next ``reset()`` starts a reproducible run."""
        self.rng = make_rng(seed)


class Agent(ABC):
    """A learner that picks an action for each state it is shown.

    The calls of one episode are ``first_action``, then ``next_action`` for every later
    step, then ``last_action`` if the episode ends in a terminal state, or ``truncate`` if
    a time limit cuts it. Agents may own threads or files: call :meth:`close` (or use the
    agent as a context manager) when done.
    """

    @abstractmethod
    def first_action(self, state: np.ndarray) -> int:
        """Return the action for the start ``state`` of an episode."""

    @abstractmethod
    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Learn from ``reward`` for the previous action, then return the action for ``state``."""

    @abstractmethod
    def last_action(self, reward: float) -> None:
        """Learn from ``reward`` for the previous action, which ended the episode."""

    def truncate(self, reward: float, state: np.ndarray) -> None:
        """Learn from ``reward`` for the last action, after which a time limit cut the episode.

        ``state`` is where the episode was cut: not a terminal state, so it is learnt as a
        step that goes on. By default this is :meth:`next_action` with its action dropped
        (the value of ``state`` is still bootstrapped from).
        """
        self.next_action(reward, state)

    def seed_with(self, experiences: Sequence[Experience]) -> None:
        """Learn from experiences given before the first episode (ignored by default)."""
        return None

    def replay(
        self, experiences: Sequence[Experience], histories: Sequence[Sequence[int]]
    ) -> None:
        """Learn again from the experiences a log kept of this agent (a resume after a crash).

        The log keeps what the agent learnt from: the steps as they came, or what an agent
        made of them (a model-based agent with a known delay relabels their actions).
        ``histories[i]`` is the past actions before ``experiences[i]``, oldest first (empty
        for an agent without a history). By default :meth:`seed_with` of the experiences.
        """
        self.seed_with(experiences)

    @property
    def learning(self) -> bool:
        """True while the next experience will be learnt from.

        False once the agent learns no more (a memory cap reached): it goes on acting on
        what it has learnt.
        """
        return True

    def save(self, path: str | Path) -> None:
        """Write the learned state to ``path`` (npz/JSON, never pickle).

        Raises:
            NotImplementedError: if the agent has no learned state.
        """
        raise NotImplementedError(f"{type(self).__name__} has no learned state to save")

    def load(self, path: str | Path) -> None:
        """Replace the learned state with the one saved at ``path``.

        Raises:
            NotImplementedError: if the agent has no learned state.
        """
        raise NotImplementedError(f"{type(self).__name__} has no learned state to load")

    def close(self) -> None:
        """Release threads and files; the agent must not be used afterwards."""
        return None

    def __enter__(self) -> Agent:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
