"""Benchmark: round-trip latency and steps/s of the env <-> agent ping-pong over ROS 2.

One process plays the env (publishes RLStateReward, waits for the RLAction); a second OS
process plays the agent (answers each state with an action), as the env and agent nodes
do. Both spin with the executor chosen by ``--executor`` (``events`` is what the nodes use).
Prints p50/p90/p99 of the round trip and the steps per second; asserts nothing.

    python tests/bench/ros_latency.py --steps 5000 --executor events
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor

from rl_common.ros import (
    ACTION_TOPIC,
    STATE_REWARD_TOPIC,
    action_to_msg,
    state_reward_to_msg,
    stream_qos,
)
from rl_common.testing import isolate_ros
from rl_msgs.msg import RLAction, RLStateReward

EXECUTORS = {"events": EventsExecutor, "single": SingleThreadedExecutor}


def spin_until(executor, done, timeout: float) -> bool:
    """Spin until ``done()`` is true; return False on timeout."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def agent_side(executor_name: str) -> None:
    """Answer every state with an action until the env sends a terminal state."""
    rclpy.init()
    node = rclpy.create_node("bench_agent")
    pub = node.create_publisher(RLAction, ACTION_TOPIC, stream_qos())
    finished = []

    def on_state(msg: RLStateReward) -> None:
        pub.publish(action_to_msg(len(msg.state)))
        if msg.terminal:
            finished.append(True)

    node.create_subscription(RLStateReward, STATE_REWARD_TOPIC, on_state, stream_qos())
    executor = EXECUTORS[executor_name]()
    executor.add_node(node)
    spin_until(executor, lambda: bool(finished), timeout=600)
    time.sleep(0.2)  # let the last action go out
    node.destroy_node()
    rclpy.try_shutdown()


def env_side(steps: int, executor_name: str) -> None:
    """Publish ``steps`` states, time each round trip, print the figures."""
    rclpy.init()
    node = rclpy.create_node("bench_env")
    replies = []
    node.create_subscription(RLAction, ACTION_TOPIC, replies.append, stream_qos())
    pub = node.create_publisher(RLStateReward, STATE_REWARD_TOPIC, stream_qos())
    executor = EXECUTORS[executor_name]()
    executor.add_node(node)
    agent = subprocess.Popen([sys.executable, __file__, "--agent", "--executor", executor_name])
    try:
        if not spin_until(executor, lambda: pub.get_subscription_count() > 0, 30):
            raise SystemExit("the agent process was not discovered")
        state = np.zeros(4)
        # warm-up until the agent's publisher has matched too
        if not spin_until(executor, lambda: _ping(pub, state, replies, executor), 30):
            raise SystemExit("no reply from the agent process")
        rtt = np.empty(steps)
        start = time.perf_counter()
        for i in range(steps):
            replies.clear()
            t0 = time.perf_counter()
            pub.publish(state_reward_to_msg(state, -1.0, i == steps - 1))
            while not replies:
                executor.spin_once(timeout_sec=1.0)
            rtt[i] = time.perf_counter() - t0
        elapsed = time.perf_counter() - start
    finally:
        agent.wait(30)
        node.destroy_node()
        rclpy.try_shutdown()
    us = rtt * 1e6
    print(f"executor={executor_name} steps={steps}")
    print(
        f"round trip us: p50={np.percentile(us, 50):.0f} p90={np.percentile(us, 90):.0f} "
        f"p99={np.percentile(us, 99):.0f} max={us.max():.0f}"
    )
    print(f"steps/s: {steps / elapsed:.0f}")


def _ping(pub, state, replies, executor) -> bool:
    replies.clear()
    pub.publish(state_reward_to_msg(state, 0.0, False))
    deadline = time.monotonic() + 0.5
    while not replies and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return bool(replies)


def main() -> None:
    """Parse the command line and run one side of the benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="timed round trips")
    parser.add_argument("--executor", choices=sorted(EXECUTORS), default="events")
    parser.add_argument("--agent", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.agent:
        agent_side(args.executor)
    else:
        isolate_ros()
        env_side(args.steps, args.executor)


if __name__ == "__main__":
    main()
