"""Agents by name, built from an environment description and typed options.

An agent's options are the keyword-only arguments of its class (``seed`` included; a
trailing underscore is dropped, so ``lambda_`` is option ``lambda``). A name may preset
some of them, as the release's named agents do (``texplore`` is the model-based agent with
five C4.5 trees averaged and real-time parallel UCT); the user's options override the
preset::

    agent = make_agent("texplore", description, seed=2, nmodels=3)

The tabular agents (Q-learning, Sarsa, Dyna, saved policy) also take ``nstates`` and
``bins``: with either set they are wrapped in :class:`Discretizing` and see grid points of
continuous states; the model-based agent plans on such a grid itself.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rl_agent.agents.discretizing import Discretizing
from rl_agent.agents.dyna import Dyna
from rl_agent.agents.model_based import ModelBasedAgent
from rl_agent.agents.qlearner import QLearner
from rl_agent.agents.random_agent import RandomAgent
from rl_agent.agents.sarsa import Sarsa
from rl_agent.agents.saved_policy import SavedPolicy
from rl_agent.models.exploration import MODES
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
    #: the option naming a file that the agent loads when it is built (its sizes must match
    #: the environment's), or "".
    file_option: str = ""


AGENTS: dict[str, AgentSpec] = {
    "random": AgentSpec(RandomAgent, "uniformly random actions (a baseline)"),
    "qlearner": AgentSpec(QLearner, "tabular Q-learning, epsilon-greedy", discretized=True),
    "sarsa": AgentSpec(Sarsa, "tabular Sarsa(lambda) with replacing traces", discretized=True),
    "dyna": AgentSpec(
        Dyna, "Q-learning plus k replayed updates from a tabular model", discretized=True
    ),
    "savedpolicy": AgentSpec(
        SavedPolicy,
        "acts greedily from a saved Q table (filename)",
        discretized=True,
        file_option="filename",
    ),
    "modelbased": AgentSpec(ModelBasedAgent, "one C4.5 tree, greedy, real-time parallel UCT"),
    "texplore": AgentSpec(
        ModelBasedAgent,
        "TEXPLORE: 5 C4.5 trees averaged, relative transitions, real-time parallel UCT",
        {"model": "c45tree", "nmodels": 5, "combo": "average", "planner": "paralleluct"},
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
        options["nstates"] = OptionSpec(
            "nstates", int, 0, arg="nstates",
            help="bins per state feature: the agent learns on grid points (0: exact states).",
        )
        options["bins"] = OptionSpec(
            "bins", str, "", arg="bins",
            help='bins for each feature, comma-separated ("12,120,4,10"), instead of nstates.',
        )
    if "explore" in options:  # the docstring points at MODES; name them
        options["explore"] = replace(options["explore"], help=f"exploration: {', '.join(MODES)}.")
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


def check_agent(name: str, **options: Any) -> None:
    """Check the agent ``name`` and its options as far as they go without an environment.

    The agent is built for a stand-in environment (two actions, one feature in [0, 1], or
    as many as ``bins`` lists) and closed, so that names, types, ranges and combinations
    are checked by the code that uses them. An agent that loads a file when it is built
    is not: its file is only required to exist (its sizes are checked against the real
    environment).

    Raises:
        ValueError: for what :func:`make_agent` rejects, or a file option left empty.
        TypeError: if an option has the wrong type.
        FileNotFoundError: if the file to load does not exist.
    """
    spec = lookup(AGENTS, name, "agent")
    chosen = validate(agent_options(name), {**spec.preset, **options}, f"agent {name!r}")
    if spec.file_option:
        path = chosen.get(spec.file_option, "")
        if not path:
            raise ValueError(
                f"agent {name!r} needs the {spec.file_option} option: the file to load"
            )
        if not Path(path).is_file():
            raise FileNotFoundError(f"agent {name!r}: no file at {spec.file_option} {path!r}")
        return
    bins = chosen.get("bins", "")
    features = len(bins.split(",")) if bins else 1
    stand_in = EnvDescription(
        num_actions=2,
        min_state=np.zeros(features),
        max_state=np.ones(features),
        max_reward=1.0,
        reward_range=1.0,
        episodic=True,
        stochastic=False,
        title="stand-in",
    )
    make_agent(name, stand_in, **options).close()
