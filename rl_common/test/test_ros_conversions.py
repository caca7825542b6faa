import numpy as np
import pytest

from rl_common import EnvDescription, Experience, ros
from rl_msgs.msg import RLEnvDescription, RLStateReward


def test_description_round_trip():
    desc = EnvDescription(6, [0, 0, 0, 0], [4, 4, 4, 3], 20.0, 30.0, True, True, "Taxi")
    back = ros.msg_to_description(ros.description_to_msg(desc))
    assert (back.num_actions, back.title, back.reward_range) == (6, "Taxi", 30.0)
    assert back.max_state.tolist() == [4, 4, 4, 3] and back.min_state.tolist() == [0] * 4
    assert (back.episodic, back.stochastic, back.max_reward) == (True, True, 20.0)
    assert ros.description_to_msg(desc).num_states == 4


def test_inconsistent_description_rejected():
    msg = ros.description_to_msg(EnvDescription(2, [0.0], [1.0], 0.0, 1.0, True, False))
    msg.num_states = 3
    with pytest.raises(ValueError, match="num_states"):
        ros.msg_to_description(msg)
    with pytest.raises(ValueError, match="num_actions"):
        ros.msg_to_description(RLEnvDescription(num_actions=0, num_states=0))


def test_experience_round_trip():
    exp = Experience([1.5, 2.0], 3, -1.25, [2.5, 2.0], True)
    back = ros.msg_to_experience(ros.experience_to_msg(exp))
    assert back.state.tolist() == [1.5, 2.0] and back.next_state.tolist() == [2.5, 2.0]
    assert (back.action, back.reward, back.terminal) == (3, -1.25, True)


def test_state_reward_round_trip_and_validation():
    state, reward, terminal = ros.msg_to_state_reward(
        ros.state_reward_to_msg(np.array([0.25, 7.0]), -3.5, True)
    )
    assert state.dtype == np.float64 and state.tolist() == [0.25, 7.0]
    assert (reward, terminal) == (-3.5, True)
    with pytest.raises(ValueError, match="finite"):
        ros.msg_to_state_reward(RLStateReward(state=[float("nan")], reward=0.0))
    with pytest.raises(ValueError, match="reward"):
        ros.msg_to_state_reward(RLStateReward(state=[1.0], reward=float("inf")))


def test_truncated_is_our_addition_and_implies_terminal():
    assert not ros.state_reward_to_msg(np.array([1.0]), 0.0, True).truncated  # the default
    msg = ros.state_reward_to_msg(np.array([1.0]), -1.0, True, truncated=True)
    assert msg.truncated and msg.terminal
    assert ros.msg_to_state_reward(msg)[2] is True
    with pytest.raises(ValueError, match="terminal must be True"):
        ros.state_reward_to_msg(np.array([1.0]), -1.0, False, truncated=True)
    with pytest.raises(ValueError, match="also be terminal"):
        ros.msg_to_state_reward(RLStateReward(state=[1.0], reward=0.0, truncated=True))


def test_action_and_info_messages():
    assert ros.action_to_msg(np.int64(4)).action == 4
    info = ros.experiment_info_to_msg(2, -12.5, 30)
    assert (info.episode_number, info.episode_reward, info.number_actions) == (2, -12.5, 30)


def test_qos_profiles():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    latched = ros.latched_qos(0)
    assert latched.depth == 1 and latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert ros.stream_qos().reliability == ReliabilityPolicy.RELIABLE
    assert ros.stream_qos().durability == DurabilityPolicy.VOLATILE
