"""The env node: serves one domain over the rl_msgs protocol of the TEXPLORE release.

Run ``ros2 run rl_env env --ros-args -p env:=taxi -p stochastic:=false -p seed:=3``.
The parameters are ``env`` (a registry name) plus every option of that domain.

Topics: publishes ``rl_env/rl_env_description``, ``rl_env/rl_seed`` and
``rl_env/rl_state_reward``, all transient-local so that an agent that starts (or restarts)
later still receives the description, every seed and the current state; subscribes to
``rl_agent/rl_action`` (apply the action, publish the outcome) and
``rl_agent/rl_experiment_info`` (reset, publish a fresh start state).
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from rclpy.parameter import Parameter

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
    run_node,
    state_reward_to_msg,
    stream_qos,
)
from rl_env import registry
from rl_msgs.msg import (
    RLAction,
    RLEnvDescription,
    RLEnvSeedExperience,
    RLExperimentInfo,
    RLStateReward,
)

#: Seed of the domain's random stream when the ``seed`` parameter is not given.
DEFAULT_SEED = 1

_ROS_TYPES = {
    bool: Parameter.Type.BOOL,
    int: Parameter.Type.INTEGER,
    float: Parameter.Type.DOUBLE,
    str: Parameter.Type.STRING,
}


class EnvNode(Node):
    """Applies the agent's actions to a domain and publishes what follows."""

    def __init__(self) -> None:
        super().__init__("rl_env")
        name = self.declare_parameter("env", "taxi").value
        options = {}
        for option in registry.option_specs(name).values():
            default = DEFAULT_SEED if option.name == "seed" else option.default
            if option.type is float:
                default = float(default)
            param = self.declare_parameter(option.name, default)
            if param.type_ != _ROS_TYPES[option.type]:
                raise TypeError(
                    f"parameter {option.name!r} must be {option.type.__name__}, "
                    f"got {param.type_.name.lower()}"
                )
            options[option.name] = param.value
        self.env = registry.make(name, **options)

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
            f"serving {self.env.description.title!r} ({name}, {options}); "
            f"{self.env.num_actions} actions, {len(seeds)} seed experiences"
        )
        self._publish_state(0.0)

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
