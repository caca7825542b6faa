r"""A robot bridge in one file: a corridor "robot" served to the agent node with default QoS.

The robot stands on cell 0..LENGTH-1 of a corridor; action 0 steps left, action 1 right;
each step costs -1 and reaching the last cell ends the episode with +10. The bridge
publishes only states (no description, no seeds): the agent node gets the description
from its parameters. Run the pair (two shells, after ``source scripts/activate.sh``)::

    python docs/examples/bridge.py --episodes 3
    rl-agent --ros-args -p agent:=qlearner -p num_actions:=2 -p "min_state:=[0.0]" \
        -p "max_state:=[7.0]" -p max_reward:=10.0 -p reward_range:=11.0 \
        -p stochastic:=false -p title:=corridor

The bridge exits with 0 after ``--episodes`` episodes.
"""

from __future__ import annotations

import argparse
import sys

import rclpy
from rclpy.executors import SingleThreadedExecutor

from rl_msgs.msg import RLAction, RLExperimentInfo, RLStateReward

LENGTH = 8


class Corridor:
    """The robot's side: a position, moved by actions."""

    def __init__(self) -> None:
        self.cell = 0

    def step(self, action: int) -> float:
        """Move by ``action`` (0 left, 1 right); return the reward."""
        self.cell = max(0, min(LENGTH - 1, self.cell + (1 if action == 1 else -1)))
        return 10.0 if self.cell == LENGTH - 1 else -1.0


def main(argv: list[str] | None = None) -> int:
    """Serve the corridor until ``--episodes`` episodes ended; return the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3)
    args = parser.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node("corridor_bridge")
    robot = Corridor()
    ended = []

    # default QoS: reliable, volatile, keep last 10 (the agent node subscribes volatile)
    state_pub = node.create_publisher(RLStateReward, "rl_env/rl_state_reward", 10)

    def publish(reward: float) -> None:
        terminal = robot.cell == LENGTH - 1
        state_pub.publish(RLStateReward(state=[float(robot.cell)], reward=reward,
                                        terminal=terminal))

    def on_action(msg: RLAction) -> None:
        if robot.cell == LENGTH - 1 or msg.action not in (0, 1):
            node.get_logger().error(f"rejected action {msg.action}")
            return
        publish(robot.step(msg.action))

    def on_info(msg: RLExperimentInfo) -> None:
        ended.append(msg.number_actions)
        print(f"bridge: episode {msg.episode_number} ended after {msg.number_actions} "
              f"actions, reward {msg.episode_reward:g}", flush=True)
        robot.cell = 0  # reset the robot, then send the new start state
        publish(0.0)

    node.create_subscription(RLAction, "rl_agent/rl_action", on_action, 10)
    node.create_subscription(RLExperimentInfo, "rl_agent/rl_experiment_info", on_info, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        # a volatile subscriber gets only what is published after it matched: wait for the
        # agent (its state subscription matched ours, its action publisher is known)
        while (state_pub.get_subscription_count() == 0
               or node.count_publishers("rl_agent/rl_action") == 0):
            executor.spin_once(timeout_sec=0.1)
        publish(0.0)
        while len(ended) < args.episodes:
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
