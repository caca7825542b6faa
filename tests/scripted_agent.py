"""An in-process, scripted stand-in for the agent node, for tests of the env node."""

from __future__ import annotations

import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor

from rl_common import EnvDescription, Experience
from rl_common.ros import (
    ACTION_TOPIC,
    DESCRIPTION_TOPIC,
    EXPERIMENT_INFO_TOPIC,
    SEED_QUEUE_DEPTH,
    SEED_TOPIC,
    STATE_REWARD_TOPIC,
    action_to_msg,
    experiment_info_to_msg,
    msg_to_description,
    msg_to_experience,
    msg_to_state_reward,
    stream_qos,
)
from rl_msgs.msg import (
    RLAction,
    RLEnvDescription,
    RLEnvSeedExperience,
    RLExperimentInfo,
    RLStateReward,
)


class ScriptedAgent:
    """Subscribes like the agent node (volatile); the test decides every action."""

    def __init__(self, name: str = "scripted_agent") -> None:
        rclpy.init()
        self.node = rclpy.create_node(name)
        self.descriptions: list[EnvDescription] = []
        self.seeds: list[Experience] = []
        self.states: list[tuple[np.ndarray, float, bool]] = []
        self.node.create_subscription(
            RLEnvDescription, DESCRIPTION_TOPIC,
            lambda m: self.descriptions.append(msg_to_description(m)), stream_qos(1),
        )
        self.node.create_subscription(
            RLEnvSeedExperience, SEED_TOPIC,
            lambda m: self.seeds.append(msg_to_experience(m)), stream_qos(SEED_QUEUE_DEPTH),
        )
        self.node.create_subscription(
            RLStateReward, STATE_REWARD_TOPIC,
            lambda m: self.states.append(msg_to_state_reward(m)), stream_qos(1),
        )
        self.action_pub = self.node.create_publisher(RLAction, ACTION_TOPIC, stream_qos())
        self.info_pub = self.node.create_publisher(
            RLExperimentInfo, EXPERIMENT_INFO_TOPIC, stream_qos()
        )
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def spin_until(self, done, timeout: float = 15.0, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def connect(self, seeds: int = 0) -> tuple[np.ndarray, float, bool]:
        """Wait for the description, ``seeds`` seeds, the first state and matched topics."""
        self.spin_until(lambda: self.descriptions and self.states and len(self.seeds) >= seeds,
                        what="description, seeds and start state")
        self.spin_until(lambda: self.action_pub.get_subscription_count() > 0
                        and self.info_pub.get_subscription_count() > 0, what="env subscriptions")
        return self.states[-1]

    def act(self, action: int) -> tuple[np.ndarray, float, bool]:
        """Publish ``action``; return the state message that answers it."""
        count = len(self.states)
        self.action_pub.publish(action_to_msg(action))
        self.spin_until(lambda: len(self.states) > count, what=f"the answer to action {action}")
        return self.states[-1]

    def end_episode(self, episode: int, reward: float, actions: int):
        """Publish the RLExperimentInfo; return the fresh start state."""
        count = len(self.states)
        self.info_pub.publish(experiment_info_to_msg(episode, reward, actions))
        self.spin_until(lambda: len(self.states) > count, what="the new start state")
        return self.states[-1]

    def no_answer(self, seconds: float = 0.5) -> bool:
        """Spin for ``seconds``; return True if no new state arrived.

        A re-send of the last state (the env re-sends it when a new subscription matched)
        is no answer.
        """
        count = len(self.states)
        last = self.states[-1] if count else None
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        return all(_same(s, last) for s in self.states[count:])

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def _same(a: tuple | None, b: tuple | None) -> bool:
    """Return True if two received (state, reward, terminal) tuples are equal."""
    if a is None or b is None:
        return a is b
    return a[0].tolist() == b[0].tolist() and a[1:] == b[1:]
