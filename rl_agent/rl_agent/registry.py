"""Agents by name, built from an environment description and typed options.

An agent's options are the keyword-only arguments of its class (``seed`` included)::

    agent = make_agent("random", description, seed=2)
"""

from __future__ import annotations

from typing import Any

from rl_agent.agents.random_agent import RandomAgent
from rl_common import Agent, EnvDescription
from rl_common.options import OptionSpec, lookup, option_specs, validate

AGENTS: dict[str, type[Agent]] = {
    "random": RandomAgent,
}


def agent_options(name: str) -> dict[str, OptionSpec]:
    """Return the options that ``make_agent(name, ...)`` accepts, by option name.

    Raises:
        ValueError: if ``name`` is not registered.
    """
    return option_specs(lookup(AGENTS, name, "agent"))


def make_agent(name: str, description: EnvDescription, **options: Any) -> Agent:
    """Build the agent registered as ``name`` for the environment ``description``.

    Raises:
        ValueError: if the name or an option is unknown (the message lists the valid ones).
        TypeError: if an option has the wrong type.
    """
    cls = lookup(AGENTS, name, "agent")
    return cls(description, **validate(agent_options(name), options, f"agent {name!r}"))
