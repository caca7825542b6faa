"""Every agent and environment option, gathered from the registries' typed option specs.

The runner's flags are this table: a name's type comes from the constructors' type hints,
its help from their ``Args:`` docstrings (``OptionSpec.help``), and which agents or domains
take it (with what default) from ``agent_options`` and ``rl_env.registry.option_specs``.
``seed`` is left out: the runner seeds both components itself (see
:mod:`rl_experiment.config`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

from rl_agent.registry import AGENTS, agent_options
from rl_env.registry import ENVIRONMENTS
from rl_env.registry import option_specs as env_options

#: The release's other spellings of an option (``--b`` is ``--v``).
ALIASES = {"b": "v", "discountfactor": "gamma"}
#: The release's flag that sets a boolean option to False; other booleans get ``--noNAME``.
NEGATIONS = {"reltrans": "abstrans", "stochastic": "deterministic"}
#: Help where the owners' docstrings describe only their own case.
HELP = {
    "stochastic": "the stochastic version of the domain (noisy moves, random starts; see "
    "the domain's page).",
    "nstates": "bins per state feature: tabular agents learn, model-based agents plan, on "
    "the grid (0: exact states).",
}


@dataclass(frozen=True)
class Option:
    """One option of the runner, as taken by any agent or environment.

    Attributes:
        name: the option's (and the flag's) name.
        type: bool, int, float or str.
        help: one sentence from the owners' docstrings.
        agents: agent name -> its default, for every agent that takes it.
        envs: environment name -> its default, for every domain that takes it.
    """

    name: str
    type: type
    help: str
    agents: dict[str, Any]
    envs: dict[str, Any]

    @property
    def negation(self) -> str:
        """The flag name that sets a boolean option to False."""
        return NEGATIONS.get(self.name, "no" + self.name)


@cache
def options() -> dict[str, Option]:
    """Return every option that some agent or environment takes, by name (``seed`` left out)."""
    types: dict[str, type] = {}
    helps: dict[str, str] = {}
    takers: dict[str, dict[str, dict[str, Any]]] = {}
    owners = [(name, agent_options(name), "agents") for name in AGENTS]
    owners += [(name, env_options(name), "envs") for name in ENVIRONMENTS]
    for owner, specs, kind in owners:
        for name, spec in specs.items():
            if name == "seed":
                continue
            if types.setdefault(name, spec.type) is not spec.type:
                raise TypeError(
                    f"option {name!r} is {types[name].__name__} elsewhere but "
                    f"{spec.type.__name__} in {owner!r}"
                )
            if not helps.get(name):
                helps[name] = HELP.get(name) or spec.help
            takers.setdefault(name, {"agents": {}, "envs": {}})[kind][owner] = spec.default
    return {name: Option(name, types[name], helps[name], **takers[name]) for name in sorted(types)}
