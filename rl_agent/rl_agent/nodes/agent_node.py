"""The agent node: runs one agent against an env (or a robot) over the rl_msgs protocol.

Run ``ros2 run rl_agent agent --ros-args -p agent:=random -p seed:=1 -p episodes:=10``.
Parameters: ``agent`` (a registry name), ``seed`` (the agent's stream is seeded with
seed + 1, as in the release), ``episodes`` (stop after this many episodes; 0 runs forever),
plus every option of the chosen agent.

The agent is built when the environment's description arrives. Seeds and a state that arrive
before the description are kept and used once the agent exists (ROS 2 does not order
messages across topics). Each state message is answered with an action on
``rl_agent/rl_action``; a terminal one with an RLExperimentInfo instead, after which the env
resets and sends the next episode's start state.
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.node import Node

from rl_agent.registry import agent_options, make_agent
from rl_common import Agent, EnvDescription, Experience
from rl_common.ros import (
    ACTION_TOPIC,
    DESCRIPTION_TOPIC,
    EXPERIMENT_INFO_TOPIC,
    SEED_QUEUE_DEPTH,
    SEED_TOPIC,
    STATE_REWARD_TOPIC,
    action_to_msg,
    experiment_info_to_msg,
    latched_qos,
    msg_to_description,
    msg_to_experience,
    msg_to_state_reward,
    reject_unknown_parameters,
    run_node,
    stream_qos,
)
from rl_msgs.msg import (
    RLAction,
    RLEnvDescription,
    RLEnvSeedExperience,
    RLExperimentInfo,
    RLStateReward,
)


class AgentNode(Node):
    """Feeds states and rewards to an agent and publishes its actions."""

    def __init__(self) -> None:
        super().__init__("rl_agent")
        self.agent_name = self.declare_parameter("agent", "random").value
        self.seed = self.declare_parameter("seed", 1).value
        self.max_episodes = self.declare_parameter("episodes", 0).value
        if self.max_episodes < 0:
            raise ValueError(f"episodes must be >= 0, got {self.max_episodes}")
        self.options = {
            name: self.declare_parameter(name, spec.default).value
            for name, spec in agent_options(self.agent_name).items()
            if name != "seed"
        }
        reject_unknown_parameters(self)
        self.agent: Agent | None = None
        self.description: EnvDescription | None = None
        self._pending_seeds: list[Experience] = []
        self._pending_state: RLStateReward | None = None
        self.episode = 0
        self.episode_reward = 0.0
        self.actions = 0

        self._action_pub = self.create_publisher(RLAction, ACTION_TOPIC, stream_qos())
        self._info_pub = self.create_publisher(
            RLExperimentInfo, EXPERIMENT_INFO_TOPIC, stream_qos()
        )
        self.create_subscription(
            RLEnvDescription, DESCRIPTION_TOPIC, self._on_description, latched_qos()
        )
        self.create_subscription(
            RLEnvSeedExperience, SEED_TOPIC, self._on_seed, latched_qos(SEED_QUEUE_DEPTH)
        )
        self.create_subscription(
            RLStateReward, STATE_REWARD_TOPIC, self._on_state, latched_qos()
        )
        self.get_logger().info(f"agent {self.agent_name!r} waiting for an environment")

    def _on_description(self, msg: RLEnvDescription) -> None:
        try:
            description = msg_to_description(msg)
        except ValueError as exc:
            self.get_logger().error(f"ignored an invalid environment description: {exc}")
            return
        if self.agent is not None:
            self.agent.close()
        self.description = description
        self.agent = make_agent(
            self.agent_name, description, seed=self.seed + 1, **self.options
        )
        self.episode, self.episode_reward, self.actions = 0, 0.0, 0
        self.get_logger().info(
            f"environment {description.title!r}: {description.num_actions} actions, "
            f"{description.num_states} features; agent {self.agent_name!r} ready"
        )
        if self._pending_seeds:
            self.agent.seed_with(self._pending_seeds)
            self._pending_seeds = []
        if self._pending_state is not None:
            state, self._pending_state = self._pending_state, None
            self._on_state(state)

    def _on_seed(self, msg: RLEnvSeedExperience) -> None:
        try:
            experience = msg_to_experience(msg)
        except ValueError as exc:
            self.get_logger().error(f"ignored an invalid seed experience: {exc}")
            return
        if self.agent is None:
            self._pending_seeds.append(experience)
        else:
            self.agent.seed_with([experience])

    def _on_state(self, msg: RLStateReward) -> None:
        if self.agent is None or self.description is None:
            self._pending_state = msg
            return
        try:
            state, reward, terminal = msg_to_state_reward(msg)
        except ValueError as exc:
            self.get_logger().error(f"ignored an invalid state message: {exc}")
            return
        if state.size != self.description.num_states:
            self.get_logger().error(
                f"ignored a state of {state.size} features; the environment has "
                f"{self.description.num_states}"
            )
            return
        if self.actions == 0:
            if terminal:
                self.get_logger().warning("the start state is terminal; asking for a reset")
                self._info_pub.publish(experiment_info_to_msg(self.episode, 0.0, 0))
                return
            action = self.agent.first_action(state)
        else:
            self.episode_reward += reward
            if terminal:
                self._end_episode(reward)
                return
            action = self.agent.next_action(reward, state)
        self.actions += 1
        self._action_pub.publish(action_to_msg(action))

    def _end_episode(self, reward: float) -> None:
        self.agent.last_action(reward)
        self.get_logger().info(
            f"Episode {self.episode} reward: {self.episode_reward:g} ({self.actions} actions)"
        )
        self._info_pub.publish(
            experiment_info_to_msg(self.episode, self.episode_reward, self.actions)
        )
        self.episode += 1
        self.episode_reward, self.actions = 0.0, 0
        if self.max_episodes and self.episode >= self.max_episodes:
            self.get_logger().info(f"finished {self.episode} episodes")
            rclpy.try_shutdown(context=self.context)

    def destroy_node(self) -> None:
        """Close the agent (its threads and files), then the node."""
        if self.agent is not None:
            self.agent.close()
            self.agent = None
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the agent node until Ctrl-C or the last episode."""
    sys.exit(run_node(AgentNode, args))


if __name__ == "__main__":
    main()
