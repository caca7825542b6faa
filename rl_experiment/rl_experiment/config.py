"""One experiment: an agent, a domain, their resolved options, the episodes and the seeds.

Seeding rule: the trial of seed ``s`` builds the domain with seed ``s`` and the agent with
seed ``s + 1``, as the env and agent nodes do (the release seeded its agent with 1 + seed);
nothing else is random. Trials are independent, so a seed's results do not depend on
which other seeds run, in what order, or where.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from rl_agent.registry import agent_options
from rl_common.options import OptionSpec, coerce
from rl_env.registry import option_specs as env_options
from rl_experiment.catalog import options as all_options

SEEDING = "environment seed = seed, agent seed = seed + 1"


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that decides an experiment's results.

    Attributes:
        agent: a name of the agent registry.
        env: a name of the environment registry.
        agent_options: every option of the agent but ``seed``, defaults included.
        env_options: every option of the domain but ``seed``, defaults included.
        nepisodes: episodes per trial (steps, for a domain run step by step).
        seeds: one trial per seed.
        prints: print every step's state, action and reward (stderr).
    """

    agent: str
    env: str
    agent_options: dict[str, Any] = field(default_factory=dict)
    env_options: dict[str, Any] = field(default_factory=dict)
    nepisodes: int = 1000
    seeds: tuple[int, ...] = (1,)
    prints: bool = False

    @property
    def options_hash(self) -> str:
        """Return 12 hex digits identifying agent, domain and options (not episodes or seeds)."""
        key = {k: v for k, v in self.to_dict().items() if k not in ("nepisodes", "seeds", "prints")}
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]

    def to_dict(self) -> dict[str, Any]:
        """Return the configuration as plain JSON values (a valid ``--config`` file)."""
        return {
            "agent": self.agent,
            "env": self.env,
            "nepisodes": self.nepisodes,
            "seeds": list(self.seeds),
            "prints": self.prints,
            "agent_options": dict(self.agent_options),
            "env_options": dict(self.env_options),
        }


def flags(specs: Iterable[str]) -> str:
    """Return the flags that set the options named in ``specs`` (``--lag/--nolag``)."""
    table = all_options()
    out = []
    for name in sorted(set(specs) - {"seed"}):
        option = table[name]
        out.append(f"--{name}/--{option.negation}" if option.type is bool else f"--{name}")
    return " ".join(out) or "nothing"


def resolve(
    agent: str,
    env: str,
    options: Mapping[str, Any],
    *,
    nepisodes: int = 1000,
    seeds: tuple[int, ...] = (1,),
    prints: bool = False,
) -> ExperimentConfig:
    """Return the configuration with ``options`` given to whichever of agent and domain take them.

    Raises:
        ValueError: for an unknown agent or domain, an option that neither takes (the message
            lists what each takes), ``nepisodes`` < 1, or no, negative or repeated seeds.
        TypeError: if an option has the wrong type.
    """
    agent_specs, env_specs = agent_options(agent), env_options(env)
    if "seed" in options:
        raise ValueError("the seed is set per trial by --seed or --seeds, not as an option")
    for name in options:
        if name not in agent_specs and name not in env_specs:
            raise ValueError(
                f"--{name} is not an option of agent {agent!r} or environment {env!r}; "
                f"agent {agent!r} takes {flags(agent_specs)}; "
                f"environment {env!r} takes {flags(env_specs)}"
            )
    if nepisodes < 1:
        raise ValueError(f"--nepisodes must be >= 1, got {nepisodes}")
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct numbers >= 0, got {list(seeds)}")
    return ExperimentConfig(
        agent,
        env,
        _filled(agent_specs, options, f"agent {agent!r}"),
        _filled(env_specs, options, f"environment {env!r}"),
        nepisodes,
        tuple(seeds),
        prints,
    )


def _filled(specs: Mapping[str, OptionSpec], options: Mapping[str, Any], owner: str) -> dict:
    return {
        name: coerce(spec, options.get(name, spec.default), owner)
        for name, spec in specs.items()
        if name != "seed"
    }


def parse_seeds(text: str) -> tuple[int, ...]:
    """Return the seeds of ``"1-30"`` or ``"1,3,5-7"`` (ranges inclusive), in the order given.

    Raises:
        ValueError: if ``text`` is not such a list, a range runs backwards or a seed repeats.
    """
    seeds: list[int] = []
    for part in text.split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not match:
            raise ValueError(f"bad seed list {text!r}: use numbers and ranges like 1-30 or 1,3,5-7")
        low, high = int(match.group(1)), int(match.group(2) or match.group(1))
        if high < low:
            raise ValueError(f"bad seed range {part.strip()!r}: it runs backwards")
        seeds.extend(range(low, high + 1))
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seed list {text!r} repeats a seed")
    return tuple(seeds)
