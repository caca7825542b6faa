"""Messages between two real OS processes: this test (env-like) and a replier (agent-like)."""

import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from conftest import HELPERS
from rl_common.ros import (
    ACTION_TOPIC,
    STATE_REWARD_TOPIC,
    state_reward_to_msg,
    stream_qos,
)
from rl_common.testing import NodeProcess
from rl_msgs.msg import RLAction, RLStateReward

N = 200


def test_state_action_round_trip_between_processes():
    rclpy.init()
    node = rclpy.create_node("env_like")
    received: list[int] = []
    got = threading.Event()

    def on_action(msg: RLAction) -> None:
        received.append(msg.action)
        got.set()

    pub = node.create_publisher(RLStateReward, STATE_REWARD_TOPIC, stream_qos(100))
    sub = node.create_subscription(RLAction, ACTION_TOPIC, on_action, stream_qos(100))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        with NodeProcess([sys.executable, str(HELPERS / "replier.py"), str(N)]) as replier:
            replier.wait_for("replier ready")
            # both directions matched: our writer has the replier's reader (a volatile
            # writer sends only to readers it matched), our reader has the replier's writer
            deadline = time.monotonic() + 20
            while pub.get_subscription_count() == 0 or sub.get_publisher_count() == 0:
                assert time.monotonic() < deadline, "the processes did not discover each other"
                executor.spin_once(timeout_sec=0.05)
            expected = []
            for i in range(N):
                terminal = i % 50 == 49
                state = [float(i), 0.25, 0.5]
                got.clear()
                pub.publish(state_reward_to_msg(state, -1.0, terminal))
                expected.append(i + 1 + 1000 * terminal)
                deadline = time.monotonic() + 5
                while not got.is_set():
                    assert time.monotonic() < deadline, f"no reply to message {i}"
                    executor.spin_once(timeout_sec=0.05)
            assert replier.wait(10) == 0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    assert received == expected
