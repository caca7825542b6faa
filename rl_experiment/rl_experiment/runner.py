"""The loop: an agent against a domain in one process, no message passing.

The loop only calls ``first_action``, ``next_action``, ``last_action`` and ``truncate``;
how the agent plans (1/actrate seconds of wall clock, a fixed number of rollouts,
background threads) is the agent's business. Episodic domains run ``nepisodes`` episodes,
each until a terminal state or the registry's step cap. The cap, like an environment's own
time limit (``Environment.truncated``), is a truncation: the agent learns the last reward
through ``truncate``, never as a terminal transition (the release learnt it through
``next_action``, whose action is not taken: the same learning). Domains that never end run
``nepisodes`` single steps, each reported as an "episode" of one step; the release's car
tasks are the exception: it cut them into episodes of the step cap (100 steps, 10 s).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, NamedTuple, TextIO

import numpy as np

from rl_agent.registry import make_agent
from rl_common import Agent, Environment, Experience
from rl_env.registry import make, spec
from rl_experiment.config import ExperimentConfig


class Episode(NamedTuple):
    """One episode of a trial (one step, for a domain run step by step).

    Attributes:
        episode: its number, from 1.
        reward: the sum of its rewards.
        steps: actions taken.
        seconds: wall-clock time it took, the agent's planning included.
    """

    episode: int
    reward: float
    steps: int
    seconds: float


def in_episodes(name: str) -> bool:
    """Return True if the domain ``name`` runs in episodes, False if step by step.

    Raises:
        ValueError: if ``name`` is not registered.
    """
    return not spec(name).stepwise


def build(config: ExperimentConfig, seed: int) -> tuple[Environment, Agent]:
    """Return the domain (seed ``seed``) and the agent (seed ``seed + 1``) of one trial.

    Raises:
        ValueError, TypeError, FileNotFoundError: for options the components reject.
    """
    env = make(config.env, seed=seed, **config.env_options)
    options = with_planner_grid(env, config.agent_options)
    agent = make_agent(config.agent, env.description, seed=seed + 1, **options)
    return env, PrintingAgent(agent) if config.prints else agent


def with_planner_grid(env: Environment, options: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``options`` with the domain's planning grid as ``bins`` where none is set.

    The release's runner planned the car tasks on a fixed grid (``env.planner_bins``: 12,
    120, 4, 10 steps) whenever ``--nstates`` was 0; so does this one for an agent that takes
    ``bins`` and sets neither ``nstates`` nor ``bins``. ``bins`` of zeros plans on exact
    states.
    """
    out = dict(options)
    grid = env.planner_bins
    if grid and "bins" in out and not out["bins"] and not out.get("nstates"):
        out["bins"] = ",".join(str(b) for b in grid)
    return out


def trial(config: ExperimentConfig, seed: int) -> Iterator[Episode]:
    """Yield the episodes of the trial of ``seed`` as they end.

    The seed experiences go to the agent once, before the first episode. The agent is
    closed when the trial ends, fails, is interrupted or the generator is closed.
    """
    env, agent = build(config, seed)
    try:
        agent.seed_with(env.seed_experiences())
        if in_episodes(config.env):
            yield from episodes(env, agent, config.nepisodes, spec(config.env).max_steps)
        else:
            yield from steps(env, agent, config.nepisodes)
    finally:
        agent.close()


def episodes(env: Environment, agent: Agent, count: int, max_steps: int) -> Iterator[Episode]:
    """Yield ``count`` episodes, each ending at a terminal state or after ``max_steps``.

    An episode that the environment truncates, or that reaches ``max_steps``, ends with
    ``agent.truncate``; one that reaches a terminal state with ``agent.last_action``.
    """
    apply, terminal, sensation = env.apply, env.terminal, env.sensation
    next_action, last_action, truncate = agent.next_action, agent.last_action, agent.truncate
    clock = time.perf_counter
    for number in range(1, count + 1):
        start = clock()
        env.reset()
        action = agent.first_action(sensation())
        total, taken = 0.0, 0
        while True:
            reward = apply(action)
            total += reward
            taken += 1
            if terminal():
                if env.truncated():
                    truncate(reward, sensation())
                else:
                    last_action(reward)
                break
            if taken == max_steps:
                truncate(reward, sensation())
                break
            action = next_action(reward, sensation())
        yield Episode(number, total, taken, clock() - start)


def steps(env: Environment, agent: Agent, count: int) -> Iterator[Episode]:
    """Yield ``count`` steps of one never-ending episode, each as an episode of one step."""
    apply, sensation, next_action = env.apply, env.sensation, agent.next_action
    clock = time.perf_counter
    start = clock()
    env.reset()
    action = agent.first_action(sensation())
    for number in range(1, count + 1):
        reward = apply(action)
        if number < count:
            action = next_action(reward, sensation())
        now = clock()
        yield Episode(number, reward, 1, now - start)
        start = now


class PrintingAgent(Agent):
    """Wraps an agent and prints each call's state, reward and action (the release's --prints).

    Args:
        agent: the agent that acts.
        stream: where to print (default: standard error).
    """

    def __init__(self, agent: Agent, stream: TextIO | None = None) -> None:
        self.agent = agent
        self.stream = stream or sys.stderr

    def _say(self, text: str) -> None:
        print(text, file=self.stream)

    def first_action(self, state: np.ndarray) -> int:
        """Return the agent's first action, printing it."""
        action = self.agent.first_action(state)
        self._say(f"first state {state.tolist()} -> action {action}")
        return action

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Return the agent's next action, printing the reward and state it was given."""
        action = self.agent.next_action(reward, state)
        self._say(f"reward {reward:g}, state {state.tolist()} -> action {action}")
        return action

    def last_action(self, reward: float) -> None:
        """Pass the final reward to the agent, printing it."""
        self.agent.last_action(reward)
        self._say(f"reward {reward:g}, terminal")

    def truncate(self, reward: float, state: np.ndarray) -> None:
        """Pass the reward and state of a truncated ending to the agent, printing them."""
        self.agent.truncate(reward, state)
        self._say(f"reward {reward:g}, state {state.tolist()}, truncated")

    def seed_with(self, experiences: Sequence[Experience]) -> None:
        """Seed the agent, printing how many experiences it got."""
        self._say(f"seeded with {len(experiences)} experiences")
        self.agent.seed_with(experiences)

    def close(self) -> None:
        """Close the agent."""
        self.agent.close()
