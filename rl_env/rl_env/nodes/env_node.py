"""The env node: serves one domain over the rl_msgs protocol of the TEXPLORE release.

Run ``ros2 run rl_env env --ros-args -p env:=taxi -p stochastic:=false -p seed:=3``, or
with a YAML file of parameters: ``--ros-args --params-file rl_env/config/fuelworld.yaml``.
Parameters: ``env`` (a registry name) plus every option of that domain, with the domain's
types and defaults (``seed`` defaults to 1). Or ``gym_id`` (for example ``CartPole-v1``)
to serve a Gymnasium environment instead, with the options of
:class:`rl_env.gym_adapters.GymEnvironment` and optional ``min_state``/``max_state``
arrays. ``env --help`` lists them all, from the same option specs the parameters are
declared from; any argument that is not a ROS argument is an error.

Topics: publishes ``rl_env/rl_env_description``, ``rl_env/rl_seed`` and
``rl_env/rl_state_reward``, all transient-local so that an agent that starts (or restarts)
later still receives the description, every seed and the current state; subscribes to
``rl_agent/rl_action`` (apply the action, publish the outcome) and
``rl_agent/rl_experiment_info`` (reset, publish a fresh start state).
"""

from __future__ import annotations

import sys
import textwrap

from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from rl_common import Environment
from rl_common.interfaces import InvalidActionError
from rl_common.options import OptionSpec, arg_docs, describe, describe_shared
from rl_common.options import option_specs as class_options
from rl_common.ros import (
    ACTION_TOPIC,
    DESCRIPTION_TOPIC,
    EXPERIMENT_INFO_TOPIC,
    SEED_TOPIC,
    STATE_REWARD_TOPIC,
    declare_options,
    description_to_msg,
    experience_to_msg,
    latched_qos,
    reject_unknown_parameters,
    run_node,
    state_reward_to_msg,
    stream_qos,
)
from rl_env import registry
from rl_env.gym_adapters import GymEnvironment
from rl_msgs.msg import (
    RLAction,
    RLEnvDescription,
    RLEnvSeedExperience,
    RLExperimentInfo,
    RLStateReward,
)

#: Seed of the domain's random stream when the ``seed`` parameter is not given.
DEFAULT_SEED = 1
#: The node's own parameters: which domain (or Gymnasium environment) it serves.
GYM_ID = OptionSpec(
    "gym_id", str, "", help="serve this Gymnasium environment (CartPole-v1, ...) instead of env."
)
ENV = OptionSpec("env", str, "taxi", help="the domain, by name (see below).")
SEED = OptionSpec("seed", int, DEFAULT_SEED, help="seed of the domain's random stream.")
#: Gymnasium bounds per feature, DOUBLE_ARRAY parameters (no default: the space's own).
GYM_BOUNDS = ("min_state", "max_state")


def gym_options() -> dict[str, OptionSpec]:
    """Return the scalar options of a Gymnasium environment served with ``gym_id``."""
    return class_options(GymEnvironment, exclude=GYM_BOUNDS)


def usage(prog: str = "env") -> str:
    """Return the ``--help`` text: every parameter, its type, default and meaning."""
    shared = {
        name: {k: v for k, v in registry.option_specs(name).items() if k != "seed"}
        for name in registry.ENVIRONMENTS
    }
    bounds = arg_docs(GymEnvironment)

    def block(entries: list[str]) -> str:
        return "\n".join(
            textwrap.fill(e, 88, initial_indent="  ", subsequent_indent="      ")
            for e in entries
        )

    gym = [describe(SEED if s.name == "seed" else s) for s in gym_options().values()]
    gym += [f"{name} (float array, default: the space's bounds): {bounds[name]}"
            for name in GYM_BOUNDS]
    names = [f"{name:11} {entry.summary}" for name, entry in registry.ENVIRONMENTS.items()]
    return "\n".join([
        f"usage: {prog} [-h] [--ros-args (-p NAME:=VALUE | --params-file FILE) ...]",
        "",
        "The env node: serves one domain over the rl_msgs topics (docs/protocol.md). It is",
        "set by ROS parameters after --ros-args; any other argument is an error.",
        "",
        "parameters:",
        block([describe(GYM_ID), describe(ENV), describe(SEED)]),
        "",
        "options of the domains (parameters too):",
        block(describe_shared(shared, "domain")),
        "",
        "domains (env):",
        block(names),
        "",
        "parameters with gym_id, instead of env and the domains' options:",
        block(gym),
    ])


class EnvNode(Node):
    """Applies the agent's actions to a domain and publishes what follows."""

    def __init__(self) -> None:
        super().__init__("rl_env")
        gym_id = declare_options(self, {"gym_id": GYM_ID}, "the env node")["gym_id"]
        self.env = self._make_gym(gym_id) if gym_id else self._make_domain()
        reject_unknown_parameters(self)

        seeds = self.env.seed_experiences()
        self._description_pub = self.create_publisher(
            RLEnvDescription, DESCRIPTION_TOPIC, latched_qos()
        )
        self._seed_pub = self.create_publisher(
            RLEnvSeedExperience, SEED_TOPIC, latched_qos(len(seeds))
        )
        self._state_pub = self.create_publisher(RLStateReward, STATE_REWARD_TOPIC, latched_qos())
        self.create_subscription(RLAction, ACTION_TOPIC, self._on_action, stream_qos())
        self.create_subscription(
            RLExperimentInfo, EXPERIMENT_INFO_TOPIC, self._on_experiment_info, stream_qos()
        )

        self._description_pub.publish(description_to_msg(self.env.description))
        for exp in seeds:
            self._seed_pub.publish(experience_to_msg(exp))
        self.get_logger().info(
            f"serving {self.env.description.title!r}; {self.env.num_actions} actions, "
            f"{self.env.description.num_states} features, {len(seeds)} seed experiences"
        )
        self._publish_state(0.0)

    def _make_domain(self) -> Environment:
        name = declare_options(self, {"env": ENV}, "the env node")["env"]
        specs = registry.option_specs(name)
        options = declare_options(self, specs, f"environment {name!r}", {"seed": DEFAULT_SEED})
        self.get_logger().info(f"domain {name!r} with options {options}")
        return registry.make(name, **options)

    def _make_gym(self, gym_id: str) -> Environment:
        bounds = {}
        for name in GYM_BOUNDS:
            self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY)
            try:
                bounds[name] = list(self.get_parameter(name).value)
            except ParameterUninitializedException:
                bounds[name] = None
        specs = gym_options()
        options = declare_options(self, specs, f"Gymnasium {gym_id!r}", {"seed": DEFAULT_SEED})
        return GymEnvironment(gym_id, **{specs[k].arg: v for k, v in options.items()}, **bounds)

    def _publish_state(self, reward: float) -> None:
        self._state_pub.publish(
            state_reward_to_msg(self.env.sensation(), reward, self.env.terminal())
        )

    def _on_action(self, msg: RLAction) -> None:
        try:
            reward = self.env.apply(msg.action)
        except InvalidActionError as exc:
            self.get_logger().error(f"rejected action {msg.action}: {exc}")
            return
        self._publish_state(reward)
        self.get_logger().debug(f"action {msg.action} -> reward {reward}")

    def _on_experiment_info(self, msg: RLExperimentInfo) -> None:
        self.get_logger().info(
            f"episode {msg.episode_number} ended: reward {msg.episode_reward:g} "
            f"in {msg.number_actions} actions; resetting"
        )
        self.env.reset()
        self._publish_state(0.0)


def main(args: list[str] | None = None) -> None:
    """Run the env node until Ctrl-C (``args``: the command line, ``sys.argv`` if None)."""
    sys.exit(run_node(EnvNode, usage, args))


if __name__ == "__main__":
    main()
