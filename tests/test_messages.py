"""Every rl_msgs type is constructed, published and received with its content intact."""

import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from rl_common.ros import latched_qos
from rl_msgs.msg import (
    RLAction,
    RLEnvDescription,
    RLEnvSeedExperience,
    RLExperimentInfo,
    RLStateReward,
)

SAMPLES = [
    RLAction(action=5),
    RLStateReward(state=[1.0, -2.5, 3.25], reward=-1.5, terminal=True, truncated=True),
    RLEnvDescription(
        num_actions=6, num_states=2, min_state_range=[0.0, -1.0], max_state_range=[4.0, 1.0],
        max_reward=20.0, reward_range=30.0, episodic=True, stochastic=False, title="Taxi",
    ),
    RLEnvSeedExperience(
        from_state=[1.0, 2.0], action=3, to_state=[1.0, 3.0], reward=-1.0, terminal=False
    ),
    RLExperimentInfo(episode_number=7, episode_reward=-12.5, number_actions=40),
]

FIELDS = {
    RLAction: ["action"],
    RLStateReward: ["state", "reward", "terminal", "truncated"],  # truncated: our addition
    RLEnvDescription: [
        "num_actions", "num_states", "min_state_range", "max_state_range", "max_reward",
        "reward_range", "episodic", "stochastic", "title",
    ],
    RLEnvSeedExperience: ["from_state", "action", "to_state", "reward", "terminal"],
    RLExperimentInfo: ["episode_number", "episode_reward", "number_actions"],
}


def values(msg):
    out = []
    for name in FIELDS[type(msg)]:
        value = getattr(msg, name)
        is_array = hasattr(value, "__len__") and not isinstance(value, str)
        out.append(list(value) if is_array else value)
    return out


def test_field_sets_match_the_message_files():
    for cls, names in FIELDS.items():
        assert list(cls.get_fields_and_field_types()) == names


@pytest.fixture
def node():
    rclpy.init()
    node = rclpy.create_node("msg_test")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


@pytest.mark.parametrize("sample", SAMPLES, ids=lambda m: type(m).__name__)
def test_publish_and_receive(node, sample):
    got = []
    topic = f"msg_test/{type(sample).__name__}"
    pub = node.create_publisher(type(sample), topic, latched_qos())
    node.create_subscription(type(sample), topic, got.append, latched_qos())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    pub.publish(sample)
    deadline = time.monotonic() + 10
    while not got and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    assert got, "message not received"
    assert values(got[0]) == values(sample)
