"""Domains by the original release's names, built from typed, validated options.

A domain's options are the keyword-only arguments of its class (``seed`` included), so the
registry, the env node's ROS parameters and the experiment runner's flags all follow one
definition::

    env = make("taxi", stochastic=False, seed=3)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from rl_common import Environment
from rl_common.options import OptionSpec, lookup, validate
from rl_common.options import option_specs as _class_options
from rl_env.envs.taxi import Taxi


@dataclass(frozen=True)
class EnvSpec:
    """A registered domain.

    Attributes:
        cls: the Environment subclass.
        summary: one line for listings and ``--help``.
        fixed: options this name fixes (for example a start and target velocity).
    """

    cls: type[Environment]
    summary: str
    fixed: Mapping[str, Any] = field(default_factory=dict)


ENVIRONMENTS: dict[str, EnvSpec] = {
    "taxi": EnvSpec(Taxi, "Taxi 5x5 (Dietterich): fetch and deliver a passenger"),
}


def option_specs(name: str) -> dict[str, OptionSpec]:
    """Return the options that ``make(name, ...)`` accepts, by option name.

    Raises:
        ValueError: if ``name`` is not registered.
    """
    spec = lookup(ENVIRONMENTS, name, "environment")
    return _class_options(spec.cls, exclude=spec.fixed)


def make(name: str, **options: Any) -> Environment:
    """Build the domain registered as ``name`` with ``options``.

    Raises:
        ValueError: if the name or an option is unknown (the message lists the valid ones),
            or an option's value is out of its range.
        TypeError: if an option has the wrong type.
    """
    spec = lookup(ENVIRONMENTS, name, "environment")
    kwargs = validate(option_specs(name), options, f"environment {name!r}")
    return spec.cls(**spec.fixed, **kwargs)
