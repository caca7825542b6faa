"""Agents by name, built from an environment description and typed options.

An agent's options are the keyword-only arguments of its class (``seed`` included; a
trailing underscore is dropped, so ``lambda_`` is option ``lambda``). A name may preset
some of them, as the release's named agents do (``texplore`` is the model-based agent with
five C4.5 trees averaged and UCT); the user's options override the preset::

    agent = make_agent("texplore", description, seed=2, nmodels=3)

The tabular agents (Q-learning, Sarsa, Dyna, saved policy) also take ``nstates`` and
``bins``: with either set they are wrapped in :class:`Discretizing` and see grid points of
continuous states; the model-based agent plans on such a grid itself.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from rl_agent.agents.discretizing import Discretizing
from rl_agent.agents.dyna import Dyna
from rl_agent.agents.model_based import ModelBasedAgent
from rl_agent.agents.qlearner import QLearner
from rl_agent.agents.random_agent import RandomAgent
from rl_agent.agents.sarsa import Sarsa
from rl_agent.agents.saved_policy import SavedPolicy
from rl_agent.planners.base import make_discretizer
from rl_common import Agent, EnvDescription
from rl_common.options import OptionSpec, lookup, option_specs, validate


@dataclass(frozen=True)
class AgentSpec:
    """A named agent: its class, a one-line summary, and the options its name presets."""

    cls: type[Agent]
    summary: str
    preset: Mapping[str, Any] = field(default_factory=dict)
    #: whether the agent takes ``nstates``/``bins`` through the :class:`Discretizing` wrapper
    #: (the model-based agent plans on a grid itself).
    discretized: bool = False


AGENTS: dict[str, AgentSpec] = {
    "random": AgentSpec(RandomAgent, "uniformly random actions (a baseline)"),
    "qlearner": AgentSpec(QLearner, "tabular Q-learning, epsilon-greedy", discretized=True),
    "sarsa": AgentSpec(Sarsa, "tabular Sarsa(lambda) with replacing traces", discretized=True),
    "dyna": AgentSpec(
        Dyna, "Q-learning plus k replayed updates from a tabular model", discretized=True
    ),
    "savedpolicy": AgentSpec(
        SavedPolicy, "acts greedily from a saved Q table (filename)", discretized=True
    ),
    "modelbased": AgentSpec(ModelBasedAgent, "one C4.5 tree, greedy, UCT"),
    "texplore": AgentSpec(
        ModelBasedAgent,
        "TEXPLORE: 5 C4.5 trees averaged, relative transitions, UCT",
        {"model": "c45tree", "nmodels": 5, "combo": "average", "planner": "uct"},
    ),
    "rmax": AgentSpec(
        ModelBasedAgent,
        "R-MAX: tabular counts, unknown -> optimistic, value iteration",
        {"model": "tabular", "explore": "unknown", "planner": "vi", "reltrans": False},
    ),
}


def agent_options(name: str) -> dict[str, OptionSpec]:
    """Return the options that ``make_agent(name, ...)`` accepts, defaults as the name sets.

    Raises:
        ValueError: if ``name`` is not registered.
    """
    spec = lookup(AGENTS, name, "agent")
    options = option_specs(spec.cls)
    if spec.discretized:
        options["nstates"] = OptionSpec("nstates", int, 0, arg="nstates")
        options["bins"] = OptionSpec("bins", str, "", arg="bins")
    for key, value in spec.preset.items():
        options[key] = replace(options[key], default=value)
    return options


def make_agent(name: str, description: EnvDescription, **options: Any) -> Agent:
    """Build the agent registered as ``name`` for the environment ``description``.

    Raises:
        ValueError: if the name or an option is unknown (the message lists the valid ones),
            or the options do not go together.
        TypeError: if an option has the wrong type.
    """
    spec = lookup(AGENTS, name, "agent")
    specs = agent_options(name)
    chosen = validate(specs, {**spec.preset, **options}, f"agent {name!r}")
    if not spec.discretized:
        return spec.cls(description, **chosen)
    nstates, bins = chosen.pop("nstates", 0), chosen.pop("bins", "")
    grid = make_discretizer(description.min_state, description.max_state, nstates, bins)
    agent = spec.cls(description, **chosen)
    return agent if grid is None else Discretizing(agent, grid)
