"""The env node: serves one domain over the rl_msgs protocol of the TEXPLORE release.

Run ``ros2 run rl_env env --ros-args -p env:=taxi -p stochastic:=false -p seed:=3``, or
with a YAML file of parameters: ``--ros-args --params-file rl_env/config/fuelworld.yaml``.
Parameters: ``env`` (a registry name) plus every option of that domain, with the domain's
types and defaults (``seed`` defaults to 1). Or ``gym_id`` (for example ``CartPole-v1``)
to serve a Gymnasium environment instead, with ``max_reward``, ``reward_range``,
``stochastic``, ``seed`` and optional ``min_state``/``max_state`` arrays (see
:class:`rl_env.gym_adapters.GymEnvironment`).

Topics: publishes ``rl_env/rl_env_description``, ``rl_env/rl_seed`` and
``rl_env/rl_state_reward``, all transient-local so that an agent that starts (or restarts)
later still receives the description, every seed and the current state; subscribes to
``rl_agent/rl_action`` (apply the action, publish the outcome) and
``rl_agent/rl_experiment_info`` (reset, publish a fresh start state).
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from rl_common import Environment
from rl_common.interfaces import InvalidActionError
from rl_common.ros import (
    ACTION_TOPIC,
    DESCRIPTION_TOPIC,
    EXPERIMENT_INFO_TOPIC,
    SEED_TOPIC,
    STATE_REWARD_TOPIC,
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



class EnvNode(Node):
    """Applies the agent's actions to a domain and publishes what follows."""

    def __init__(self) -> None:
        super().__init__("rl_env")
        gym_id = self.declare_parameter("gym_id", "").value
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

    def _typed_parameter(self, name: str, default: Any) -> Any:
        # rclpy fixes the parameter's type from the default and rejects an override of
        # another type (InvalidParameterTypeException: exit code 2 in run_node)
        return self.declare_parameter(name, default).value

    def _make_domain(self) -> Environment:
        name = self.declare_parameter("env", "taxi").value
        options = {}
        for option in registry.option_specs(name).values():
            default = DEFAULT_SEED if option.name == "seed" else option.default
            if option.type is float:
                default = float(default)
            options[option.name] = self._typed_parameter(option.name, default)
        self.get_logger().info(f"domain {name!r} with options {options}")
        return registry.make(name, **options)

    def _make_gym(self, gym_id: str) -> Environment:
        bounds = {}
        for name in ("min_state", "max_state"):
            self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY)
            try:
                bounds[name] = list(self.get_parameter(name).value)
            except ParameterUninitializedException:
                bounds[name] = None
        return GymEnvironment(
            gym_id,
            max_reward=self._typed_parameter("max_reward", 1.0),
            reward_range=self._typed_parameter("reward_range", 1.0),
            stochastic=self._typed_parameter("stochastic", True),
            seed=self._typed_parameter("seed", DEFAULT_SEED),
            **bounds,
        )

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
    """Run the env node until Ctrl-C."""
    sys.exit(run_node(EnvNode, args))


if __name__ == "__main__":
    main()
