"""The agent node: runs one agent against an env (or a robot) over the rl_msgs protocol.

Run ``ros2 run rl_agent agent --ros-args -p agent:=random -p seed:=1 -p episodes:=10``.
Parameters: ``agent`` (a registry name), ``seed`` (the agent's stream is seeded with
seed + 1, as in the release), ``episodes`` (stop after this many episodes; 0 runs forever),
``steps`` (stop after this many actions in all, which also ends a domain that never
ends; 0: no limit), plus every option of the chosen agent. ``agent --help`` lists them all.

The options are checked when the node starts (:func:`rl_agent.registry.check_agent`), so
a bad one stops it at once with one line and exit code 2. The agent is built when the
environment's description arrives. Seeds and a state that arrive before the description
are kept and used once the agent exists (ROS 2 does not order messages across topics).
Each state message is answered with an action on ``rl_agent/rl_action``; a terminal one
with an RLExperimentInfo instead, after which the env resets and sends the next episode's
start state. Episodes are numbered from 1, as in the experiment runner's files; a line
reports each episode, and one every ``PROGRESS_SECONDS`` within a long one.
"""

from __future__ import annotations

import sys
import textwrap
import time

import rclpy
from rclpy.node import Node

from rl_agent.registry import AGENTS, agent_options, check_agent, make_agent
from rl_common import Agent, EnvDescription, Experience
from rl_common.options import OptionSpec, describe, describe_shared
from rl_common.ros import (
    ACTION_TOPIC,
    DESCRIPTION_TOPIC,
    EXPERIMENT_INFO_TOPIC,
    SEED_QUEUE_DEPTH,
    SEED_TOPIC,
    STATE_REWARD_TOPIC,
    NodeError,
    action_to_msg,
    declare_options,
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

#: Seconds between progress lines within one episode.
PROGRESS_SECONDS = 5.0
#: The node's own parameters; the agent's options follow from the chosen agent.
PARAMETERS = {
    "agent": OptionSpec("agent", str, "random", help="the agent, by name (see below)."),
    "seed": OptionSpec(
        "seed", int, 1, help="the run's seed; the agent's random stream gets seed + 1."
    ),
    "episodes": OptionSpec(
        "episodes", int, 0, help="stop after this many episodes (0: no limit)."
    ),
    "steps": OptionSpec(
        "steps", int, 0,
        help="stop after this many actions in all (0: no limit); ends a domain that never "
        "ends.",
    ),
}


def options_of(name: str) -> dict[str, OptionSpec]:
    """Return the options of agent ``name`` that are node parameters (``seed`` is the node's).

    Raises:
        ValueError: if ``name`` is not registered.
    """
    return {k: v for k, v in agent_options(name).items() if k != "seed"}


def usage(prog: str = "agent") -> str:
    """Return the ``--help`` text: every parameter, its type, default and meaning."""

    def block(entries: list[str]) -> str:
        return "\n".join(
            textwrap.fill(e, 88, initial_indent="  ", subsequent_indent="      ")
            for e in entries
        )

    shared = {name: options_of(name) for name in AGENTS}
    names = [f"{name:12} {spec.summary}" for name, spec in AGENTS.items()]
    return "\n".join([
        f"usage: {prog} [-h] [--ros-args (-p NAME:=VALUE | --params-file FILE) ...]",
        "",
        "The agent node: runs one agent against the env node (or a robot) over the rl_msgs",
        "topics (docs/protocol.md). It is set by ROS parameters after --ros-args; any other",
        "argument is an error. Bad options stop it at start: one line, exit code 2. Exit",
        "codes: 0 done (episodes or steps reached), 2 bad options, 130 Ctrl-C, 143 SIGTERM.",
        "",
        "parameters:",
        block([describe(spec) for spec in PARAMETERS.values()]),
        "",
        "options of the agents (parameters too):",
        block(describe_shared(shared, "agent")),
        "",
        "agents (agent):",
        block(names),
    ])


class AgentNode(Node):
    """Feeds states and rewards to an agent and publishes its actions."""

    def __init__(self) -> None:
        super().__init__("rl_agent")
        own = declare_options(self, {"agent": PARAMETERS["agent"]}, "the agent node")
        self.agent_name = own["agent"]
        specs = options_of(self.agent_name)
        own.update(
            declare_options(self, {k: PARAMETERS[k] for k in ("seed", "episodes", "steps")},
                            "the agent node")
        )
        self.seed, self.max_episodes, self.max_steps = own["seed"], own["episodes"], own["steps"]
        for name in ("episodes", "steps"):
            if own[name] < 0:
                raise ValueError(f"{name} must be >= 0, got {own[name]}")
        self.options = declare_options(self, specs, f"agent {self.agent_name!r}")
        reject_unknown_parameters(self)
        check_agent(self.agent_name, **self.options)
        self.agent: Agent | None = None
        self.description: EnvDescription | None = None
        self._pending_seeds: list[Experience] = []
        self._pending_state: RLStateReward | None = None
        self.episode = 1
        self.episode_reward = 0.0
        self.actions = 0
        self.total_actions = 0
        self._reported_at = time.monotonic()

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
            self.agent = None
        self.description = description
        try:
            self.agent = make_agent(
                self.agent_name, description, seed=self.seed + 1, **self.options
            )
        except (ValueError, TypeError, OSError) as exc:
            raise NodeError(
                f"agent {self.agent_name!r} cannot act in {description.title!r}: {exc}"
            ) from None
        self.episode, self.episode_reward, self.actions = 1, 0.0, 0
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
        if self.max_steps and self.total_actions >= self.max_steps:
            self.get_logger().info(
                f"stopped after {self.total_actions} actions (steps); episode {self.episode} "
                f"unfinished: reward {self.episode_reward:g} in {self.actions} actions"
            )
            rclpy.try_shutdown(context=self.context)
            return
        self.actions += 1
        self.total_actions += 1
        self._action_pub.publish(action_to_msg(action))
        now = time.monotonic()
        if now - self._reported_at >= PROGRESS_SECONDS:
            self._reported_at = now
            self.get_logger().info(
                f"episode {self.episode}: {self.actions} actions so far, reward "
                f"{self.episode_reward:g}"
            )

    def _end_episode(self, reward: float) -> None:
        self.agent.last_action(reward)
        self.get_logger().info(
            f"Episode {self.episode} reward: {self.episode_reward:g} ({self.actions} actions)"
        )
        self._info_pub.publish(
            experiment_info_to_msg(self.episode, self.episode_reward, self.actions)
        )
        self._reported_at = time.monotonic()
        if self.max_episodes and self.episode >= self.max_episodes:
            self.get_logger().info(f"finished {self.episode} episodes")
            rclpy.try_shutdown(context=self.context)
        self.episode += 1
        self.episode_reward, self.actions = 0.0, 0

    def destroy_node(self) -> None:
        """Close the agent (its threads and files), then the node."""
        if self.agent is not None:
            self.agent.close()
            self.agent = None
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the agent node until Ctrl-C or the last episode (``args``: the command line)."""
    sys.exit(run_node(AgentNode, usage, args))


if __name__ == "__main__":
    main()
