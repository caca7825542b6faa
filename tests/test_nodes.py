"""The installed env and agent executables, started as separate processes."""

import re
import time

import pytest

from rl_common.testing import NodeProcess, executable

ENV = executable("rl_env", "env")
AGENT = executable("rl_agent", "agent")


def ros_args(**params):
    args = ["--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    return args


def episode_rewards(output, pattern):
    return [float(m) for m in re.findall(pattern, output)]


def test_agent_and_env_run_episodes_and_stop():
    with NodeProcess([ENV, *ros_args(env="taxi", seed=2)]) as env:
        env.wait_for("serving 'Taxi'")
        with NodeProcess([AGENT, *ros_args(agent="random", seed=2, episodes=2)]) as agent:
            assert agent.wait(60) == 0, agent.output
        env.wait_for("episode 1 ended", timeout=10)
    agent_rewards = episode_rewards(agent.output, r"Episode \d+ reward: (-?[\d.]+)")
    env_rewards = episode_rewards(env.output, r"episode \d+ ended: reward (-?[\d.]+)")
    assert len(agent_rewards) == 2 and agent_rewards == env_rewards[:2]
    assert "finished 2 episodes" in agent.output
    # a taxi episode ends with the +20 put-down, after at least two moves and a pick-up
    assert all(r <= 20 - 3 for r in agent_rewards)


def test_texplore_agent_node_learns_over_ros():
    # FrozenLake: short episodes (a hole, the goal or the 100-step limit end them)
    with NodeProcess([ENV, *ros_args(gym_id="FrozenLake-v1", seed=1)]) as env:
        env.wait_for("serving 'Gymnasium FrozenLake-v1'")
        agent_args = ros_args(agent="texplore", seed=1, episodes=3, rollouts=100)
        with NodeProcess([AGENT, *agent_args]) as agent:
            assert agent.wait(120) == 0, agent.output
    rewards = episode_rewards(agent.output, r"Episode \d+ reward: (-?[\d.]+)")
    assert len(rewards) == 3 and all(r in (0.0, 1.0) for r in rewards)
    env.wait_for("episode 2 ended")


def test_late_agent_still_gets_description_and_state():
    with NodeProcess([ENV, *ros_args(env="taxi", seed=3)]) as env:
        env.wait_for("serving")
        time.sleep(1.5)  # everything the env publishes at start is long gone by now
        with NodeProcess([AGENT, *ros_args(seed=3, episodes=1)]) as agent:
            assert agent.wait(60) == 0, agent.output
            assert "environment 'Taxi': 6 actions, 4 features" in agent.output


@pytest.mark.parametrize(
    "command,message",
    [
        ([ENV, *ros_args(env="cab")], "unknown environment 'cab'; valid names:"),
        ([ENV, *ros_args(stochastic=3)], "stochastic"),
        ([AGENT, *ros_args(agent="nope")], "unknown agent 'nope'; valid names:"),
        ([AGENT, *ros_args(episodes=-1)], "episodes must be >= 0"),
        ([AGENT, *ros_args(gamma=0.9)], "unknown parameter(s) gamma; valid parameters: agent,"),
    ],
)
def test_bad_parameters_give_one_line_error(command, message):
    with NodeProcess(command) as proc:
        assert proc.wait(20) == 2
    assert message in proc.output
    assert "Traceback" not in proc.output
