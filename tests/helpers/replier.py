"""Agent-like test process: answers every RLStateReward with an RLAction.

The action is ``round(sum(state)) + 1000 * terminal``, so the test can check content and
order. Exits after ``argv[1]`` messages, or on Ctrl-C.
"""

import sys

import rclpy

from rl_common.ros import ACTION_TOPIC, STATE_REWARD_TOPIC, action_to_msg, run_node, stream_qos
from rl_msgs.msg import RLAction, RLStateReward


class Replier(rclpy.node.Node):
    def __init__(self, count: int) -> None:
        super().__init__("replier")
        self.left = count
        self.pub = self.create_publisher(RLAction, ACTION_TOPIC, stream_qos(100))
        self.create_subscription(RLStateReward, STATE_REWARD_TOPIC, self.on_state, stream_qos(100))
        self.get_logger().info("replier ready")

    def on_state(self, msg: RLStateReward) -> None:
        self.pub.publish(action_to_msg(round(sum(msg.state)) + 1000 * msg.terminal))
        self.left -= 1
        if self.left == 0:
            rclpy.try_shutdown(context=self.context)


if __name__ == "__main__":
    # the count is this script's own argument, not one for run_node's command line
    count = int(sys.argv[1])
    sys.exit(run_node(lambda: Replier(count), lambda prog: f"usage: {prog} COUNT", sys.argv[:1]))
