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
from rl_env.envs.cartpole import CartPole
from rl_env.envs.carvelocity import CarVelocity
from rl_env.envs.energyrooms import EnergyRooms
from rl_env.envs.fourrooms import FourRooms
from rl_env.envs.fuelworld import FuelWorld
from rl_env.envs.lightworld import LightWorld
from rl_env.envs.mountaincar import MountainCar
from rl_env.envs.stocks import Stocks
from rl_env.envs.taxi import Taxi
from rl_env.envs.tworooms import TwoRooms


@dataclass(frozen=True)
class EnvSpec:
    """A registered domain.

    Attributes:
        cls: the Environment subclass.
        summary: one line for listings and ``--help``.
        gym_name: the name in its Gymnasium id, ``rl_env/<gym_name>-v0``.
        fixed: options this name fixes (for example a start and target velocity).
        max_steps: the release's step cap for one episode in the experiment runner (also
            the Gymnasium time limit).
        stepwise: the experiment runner runs it as one endless episode, step by step, as
            the release did (Light World, Stocks). Every other domain runs in episodes,
            the never-terminal car tasks included (episodes of ``max_steps``).
    """

    cls: type[Environment]
    summary: str
    gym_name: str
    fixed: Mapping[str, Any] = field(default_factory=dict)
    max_steps: int = 1000
    stepwise: bool = False


ENVIRONMENTS: dict[str, EnvSpec] = {
    "taxi": EnvSpec(Taxi, "Taxi 5x5 (Dietterich): fetch and deliver a passenger", "Taxi"),
    "fuelworld": EnvSpec(
        FuelWorld, "Fuel World: reach the goal, refuelling on costly fuel rows", "FuelWorld"
    ),
    "mcar": EnvSpec(MountainCar, "Mountain Car, optional observation delay", "MountainCar"),
    "cartpole": EnvSpec(CartPole, "Cart-Pole balancing", "CartPole"),
    "lightworld": EnvSpec(
        LightWorld,
        "Light World: key, lock and door in four rooms (non-episodic)",
        "LightWorld",
        stepwise=True,
    ),
    "car2to7": EnvSpec(
        CarVelocity,
        "car velocity control from 2 to 7 m/s",
        "Car2to7",
        {"start": 2, "target": 7, "random_velocities": False},
        100,
    ),
    "car7to2": EnvSpec(
        CarVelocity,
        "car velocity control from 7 to 2 m/s",
        "Car7to2",
        {"start": 7, "target": 2, "random_velocities": False},
        100,
    ),
    "carrandom": EnvSpec(
        CarVelocity,
        "car velocity control between random integer velocities 0-11 m/s",
        "CarRandom",
        {"random_velocities": True, "start": 2, "target": 7},  # start/target unused,
        100,
    ),
    "car2to5": EnvSpec(
        CarVelocity,
        "car velocity control from 2 to 5 m/s (the paper's physical task)",
        "Car2to5",
        {"start": 2, "target": 5, "random_velocities": False},
        100,
    ),
    "fourrooms": EnvSpec(FourRooms, "Four Rooms 11x11 gridworld", "FourRooms"),
    "tworooms": EnvSpec(TwoRooms, "Two Rooms 5x11 gridworld, optional action delay", "TwoRooms"),
    "energy": EnvSpec(EnergyRooms, "Four Rooms with energy and refuelling stations", "EnergyRooms"),
    "stocks": EnvSpec(
        Stocks,
        "Stocks: sectors of rising and falling stocks (non-episodic)",
        "Stocks",
        stepwise=True,
    ),
}


def spec(name: str) -> EnvSpec:
    """Return the registry entry of ``name``.

    Raises:
        ValueError: if ``name`` is not registered (the message lists the valid names).
    """
    return lookup(ENVIRONMENTS, name, "environment")


def option_specs(name: str) -> dict[str, OptionSpec]:
    """Return the options that ``make(name, ...)`` accepts, by option name.

    Raises:
        ValueError: if ``name`` is not registered.
    """
    entry = spec(name)
    return _class_options(entry.cls, exclude=entry.fixed)


def make(name: str, **options: Any) -> Environment:
    """Build the domain registered as ``name`` with ``options``.

    Raises:
        ValueError: if the name or an option is unknown (the message lists the valid ones),
            or an option's value is out of its range.
        TypeError: if an option has the wrong type.
    """
    entry = spec(name)
    kwargs = validate(option_specs(name), options, f"environment {name!r}")
    return entry.cls(**entry.fixed, **kwargs)
