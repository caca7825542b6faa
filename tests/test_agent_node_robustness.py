"""The agent node against what a real robot setup throws at it: bridges, bad messages, crashes,
restarts, run-time parameters, signals; and its results against the experiment runner's."""

import math
import os
import re
import signal
import struct
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from conftest import WS_ROOT
from rl_common import EnvDescription
from rl_common.ros import (
    DESCRIPTION_TOPIC,
    SEED_TOPIC,
    STATE_REWARD_TOPIC,
    description_to_msg,
    stream_qos,
)
from rl_common.testing import NodeProcess, executable
from rl_experiment.config import ExperimentConfig
from rl_experiment.runner import trial
from rl_msgs.msg import RLEnvDescription, RLEnvSeedExperience, RLStateReward

ENV = executable("rl_env", "env")
AGENT = executable("rl_agent", "agent")
BRIDGE = WS_ROOT / "docs" / "examples" / "bridge.py"
EPISODE = r"Episode (\d+) reward: (-?[\d.]+) \((\d+) actions\)"


def ros_args(**params):
    args = ["--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    return args


def episodes_seen(proc):
    return len(re.findall(EPISODE, proc.output))


def still_serving(agent, env, timeout=30):
    """Wait for one more episode of the pair: both nodes are up and talking."""
    seen = episodes_seen(agent)
    agent.wait_for(EPISODE, timeout=timeout, count=seen + 1)
    assert agent.proc.poll() is None and env.proc.poll() is None


class Injector:
    """A third node in the test process that publishes whatever a test wants."""

    def __init__(self):
        rclpy.init()
        self.node = rclpy.create_node("injector")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def publish(self, msg_type, topic, msg):
        pub = self.node.create_publisher(msg_type, topic, stream_qos(10))
        self.spin_until(lambda: pub.get_subscription_count() > 0)
        pub.publish(msg)
        self.spin(0.2)
        self.node.destroy_publisher(pub)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def spin_until(self, done, timeout=20.0):
        end = time.monotonic() + timeout
        while not done():
            assert time.monotonic() < end, "timed out"
            self.executor.spin_once(timeout_sec=0.02)

    def set_parameters(self, node_name, **values):
        client = AsyncParameterClient(self.node, node_name)
        self.spin_until(lambda: client.wait_for_services(timeout_sec=0.0))
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        self.spin_until(future.done)
        return future.result().results

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


@pytest.fixture
def injector():
    made = Injector()
    yield made
    made.close()


def test_a_default_qos_bridge_that_publishes_only_states_gets_actions():
    description = ros_args(agent="qlearner", seed=1, num_actions=2, max_reward=10.0,
                           reward_range=11.0, stochastic="false", title="corridor")
    description += ["-p", "min_state:=[0.0]", "-p", "max_state:=[7.0]"]
    with NodeProcess([AGENT, *description]) as agent:
        agent.wait_for("environment 'corridor': 2 actions, 1 features", timeout=60)
        with NodeProcess([sys.executable, str(BRIDGE), "--episodes", "3"]) as bridge:
            assert bridge.wait(60) == 0, bridge.output + agent.output
    assert len(re.findall(r"bridge: episode \d+ ended after \d+ actions", bridge.output)) == 3
    assert [int(m[0]) for m in re.findall(EPISODE, agent.output)][:3] == [1, 2, 3]


def test_bad_messages_are_rejected_and_the_pair_goes_on(injector):
    with NodeProcess([ENV, *ros_args(env="taxi", seed=2, max_steps=40)]) as env:
        env.wait_for("serving 'Taxi'")
        agent_args = ros_args(agent="random", seed=2, max_steps=40)
        with NodeProcess([AGENT, *agent_args]) as agent:
            still_serving(agent, env, timeout=60)
            four = [1.0, 1.0, 0.0, 1.0]
            bad = [
                (RLEnvSeedExperience, SEED_TOPIC,
                 RLEnvSeedExperience(from_state=[1.0, 1.0, 0.0], action=0, to_state=[1.0] * 3),
                 "ignored a seed experience: 3 features; the environment has 4"),
                (RLEnvSeedExperience, SEED_TOPIC,
                 RLEnvSeedExperience(from_state=four, action=7, to_state=four),
                 r"ignored a seed experience: action 7 is out of range \[0, 6\)"),
                (RLEnvSeedExperience, SEED_TOPIC,
                 RLEnvSeedExperience(from_state=four, action=0, to_state=four, reward=math.nan),
                 "ignored an invalid seed experience: reward must be finite"),
                (RLStateReward, STATE_REWARD_TOPIC, RLStateReward(state=[3e38, 1.0, 0.0, 1.0]),
                 r"ignored a state message: feature 0 is 3e\+38, outside \[0, 4\]"),
                (RLStateReward, STATE_REWARD_TOPIC, RLStateReward(state=four, reward=3e38),
                 r"ignored a state message: reward 3e\+38 is outside \[-10, 20\]"),
                (RLStateReward, STATE_REWARD_TOPIC, RLStateReward(state=[1.0, 2.0]),
                 "ignored a state message: 2 features; the environment has 4"),
                (RLStateReward, STATE_REWARD_TOPIC, RLStateReward(state=[math.inf] * 4),
                 "ignored an invalid state message"),
                (RLEnvDescription, DESCRIPTION_TOPIC,
                 description_to_msg(EnvDescription(3, [0.0] * 3, [1.0] * 3, 1.0, 1.0, True,
                                                   False, "intruder")),
                 r"refused a different description \('intruder': 3 actions, 3 features\) "
                 r"while serving 'Taxi'"),
            ]
            for msg_type, topic, msg, line in bad:
                # retried: a volatile reader may drop what a just-matched writer sends at
                # once, and the agent keeps only the newest state (depth 1) while the pair
                # streams hundreds of states a second, so an injected state can be replaced
                for attempt in range(20):
                    injector.publish(msg_type, topic, msg)
                    try:
                        agent.wait_for(line, timeout=2.0)
                        break
                    except TimeoutError:
                        if attempt == 19:
                            raise
                still_serving(agent, env)
            # run-time parameters: applied, or refused with a reason
            (result,) = injector.set_parameters("rl_agent", agent="qlearner")
            assert not result.successful and "read-only" in result.reason
            (result,) = injector.set_parameters("rl_agent", episodes=-1)
            assert not result.successful and result.reason == "episodes must be >= 0, got -1"
            (result,) = injector.set_parameters("rl_env", env="fuelworld")
            assert not result.successful and "read-only" in result.reason
            (result,) = injector.set_parameters("rl_env", max_steps=-2)
            assert not result.successful and "max_steps must be >= -1" in result.reason
            (result,) = injector.set_parameters("rl_agent", episodes=episodes_seen(agent) + 2)
            assert result.successful
            assert agent.wait(60) == 0, agent.output
    assert re.search(r"finished \d+ episodes", agent.output)
    assert "refused" not in env.output and "Traceback" not in agent.output + env.output


def test_kill_9_then_a_restart_resumes_from_the_log(tmp_path):
    save = tmp_path / "save"
    params = dict(agent="qlearner", seed=4, max_steps=30, save_path=str(save),
                  save_period=1.0)
    with NodeProcess([ENV, *ros_args(env="taxi", seed=4, max_steps=30)]) as env:
        env.wait_for("serving 'Taxi'")
        with NodeProcess([AGENT, *ros_args(**params)]) as agent:
            agent.wait_for(r"saved the agent after [1-9]\d* experiences", timeout=60)
            agent.wait_for(EPISODE, count=3, timeout=60)
            agent.proc.kill()
            agent.wait(10)
        # whole records in the log (header 16 bytes; a taxi record 81): a torn one is dropped
        logged = ((save / "experiences.log").stat().st_size - 16) // 81
        with NodeProcess([AGENT, *ros_args(**params)]) as again:
            line = again.wait_for(r"resumed from .*: snapshot of \d+ experiences, \d+ "
                                  r"replayed from the log", timeout=60)[0]
            still_serving(again, env, timeout=60)
            # the episodes are numbered on, also in RLExperimentInfo (the env's log); the
            # kill may come between an episode's count and its log line
            ended = max(int(n) for n, _, _ in re.findall(EPISODE, agent.output))
            resumed = int(re.findall(EPISODE, again.output)[0][0])
            assert ended < resumed <= ended + 2 and f"episode {resumed} next" in line
            env.wait_for(f"episode {resumed} ended", timeout=10)
            again.proc.send_signal(signal.SIGINT)
            assert again.wait(30) == 0
        snapshot, replayed = map(int, re.findall(r"(\d+) (?:experiences|replayed)", line))
        # the kill may come between episode 3's last log line and its last record: at most
        # that step is lost (found in a fresh-clone run: 89 records)
        assert snapshot > 0 and snapshot + replayed == logged >= 30 * 3 - 1
        # the same directory with other options is refused, with what differs
        with NodeProcess([AGENT, *ros_args(**{**params, "alpha": 0.5})]) as other:
            assert other.wait(60) == 2
        assert "holds another run (options.alpha: 0.3 -> 0.5)" in other.output, other.output



def test_the_log_of_an_agent_with_a_history_holds_the_histories_up_to_the_cap(tmp_path):
    save = tmp_path / "save"
    params = dict(agent="modelbased", history=2, rollouts=5, seed=4, max_steps=20,
                  save_path=str(save), max_experiences=30)
    with NodeProcess([ENV, *ros_args(env="taxi", seed=4, max_steps=20)]) as env:
        env.wait_for("serving 'Taxi'")
        with NodeProcess([AGENT, *ros_args(**params)]) as agent:
            agent.wait_for(EPISODE, count=2, timeout=600)  # numba may compile first
            agent.proc.send_signal(signal.SIGINT)
            assert agent.wait(30) == 0, agent.output
    data = (save / "experiences.log").read_bytes()
    assert struct.unpack_from("<8sII", data) == (b"TXPLOG02", 4, 2)  # 4 features, k = 2
    size = 1 + 4 + 8 + 2 * 4 * 8 + 2 * 4 + 4
    histories = [struct.unpack_from("<2i", data, 16 + i * size + size - 12)
                 for i in range((len(data) - 16) // size)]
    # 2 episodes of 20 steps, Taxi has no seeds: the first 30 experiences were learnt,
    # and logged, the rest neither
    assert len(histories) == 30
    assert agent.output.count("learnt from max_experiences experiences") == 1, agent.output
    # each episode starts with an empty history (padded with -1), then one action, then
    # the last two
    assert histories[0] == (-1, -1) and all(0 <= a < 6 for a in histories[5])
    assert any(h[0] >= 0 and h[1] == -1 for h in histories)


def test_results_over_ros_equal_the_runners():
    # Q-learning is deterministic for a seed; the runner caps a taxi episode at 1000 actions
    seed, count = 3, 3
    runner = [(e.reward, e.steps)
              for e in trial(ExperimentConfig(agent="qlearner", env="taxi", nepisodes=count),
                             seed)]
    with NodeProcess([ENV, *ros_args(env="taxi", seed=seed)]) as env:
        env.wait_for("serving 'Taxi'.*episodes capped at 1000 actions")
        agent_args = ros_args(agent="qlearner", seed=seed, episodes=count, max_steps=1000)
        with NodeProcess([AGENT, *agent_args]) as agent:
            assert agent.wait(120) == 0, agent.output
    over_ros = [(float(r), int(n)) for _, r, n in re.findall(EPISODE, agent.output)]
    assert over_ros == runner


def test_a_restarted_env_keeps_the_agent_and_another_env_is_taken_when_the_first_is_gone():
    agent_args = ros_args(agent="random", seed=5, max_steps=30, env_timeout=1.0)
    taxi = [ENV, *ros_args(env="taxi", seed=5, max_steps=30)]
    with NodeProcess([AGENT, *agent_args]) as agent:
        with NodeProcess(taxi) as env:
            agent.wait_for("environment 'Taxi'.*ready", timeout=60)
            still_serving(agent, env)
            assert env.stop() == 0
        with NodeProcess(taxi) as env:  # the same description: the agent is kept
            still_serving(agent, env, timeout=60)
            assert env.stop() == 0
        assert len(re.findall("agent 'random' ready", agent.output)) == 1
        fuel = [ENV, *ros_args(env="fuelworld", seed=5, max_steps=30)]
        with NodeProcess(fuel) as env:  # another environment, once the taxi is silent
            agent.wait_for("environment 'Fuel World.*': 8 actions, 3 features", timeout=60)
            still_serving(agent, env, timeout=60)
    assert "Traceback" not in agent.output


def test_a_stray_description_leaves_a_pair_that_pauses_alone(injector, tmp_path):
    stray = description_to_msg(EnvDescription(3, [0.0] * 3, [1.0] * 3, 1.0, 1.0, True, False,
                                              "intruder"))
    with NodeProcess([ENV, *ros_args(env="taxi", seed=7, max_steps=30)]) as env:
        env.wait_for("serving 'Taxi'")
        params = ros_args(agent="qlearner", seed=7, max_steps=30, env_timeout=1.0,
                          save_path=str(tmp_path / "save"))
        with NodeProcess([AGENT, *params]) as agent:
            still_serving(agent, env, timeout=60)
            for attempt in range(20):  # retried: see test_bad_messages_...
                injector.publish(RLEnvDescription, DESCRIPTION_TOPIC, stray)
                try:
                    agent.wait_for("refused a different description", timeout=2.0)
                    break
                except TimeoutError:
                    if attempt == 19:
                        raise
            still_serving(agent, env)
            os.kill(env.proc.pid, signal.SIGSTOP)  # the env pauses for 2 env_timeouts
            time.sleep(2.0)
            os.kill(env.proc.pid, signal.SIGCONT)
            still_serving(agent, env)
    assert agent.output.count("agent 'qlearner' ready") == 1, agent.output
    for sign in ("switch", "FATAL", "Traceback"):
        assert sign not in agent.output, agent.output


def test_sigint_to_a_launch_like_process_group_ends_every_node_with_0(tmp_path):
    # ros2 launch: Ctrl-C reaches the whole process group, then launch signals each node
    logs = [tmp_path / "env.log", tmp_path / "agent.log"]
    commands = [[ENV, *ros_args(env="taxi", max_steps=50)],
                [AGENT, *ros_args(agent="qlearner", max_steps=50)]]
    procs = []
    for command, log in zip(commands, logs, strict=True):
        group = procs[0].pid if procs else 0
        with open(log, "w") as out:
            procs.append(subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT,
                                          stdin=subprocess.DEVNULL, process_group=group,
                                          env={**os.environ, "PYTHONUNBUFFERED": "1"}))
    try:
        deadline = time.monotonic() + 90
        while not re.search(EPISODE, logs[1].read_text()):
            assert time.monotonic() < deadline, logs[1].read_text()
            time.sleep(0.2)
        os.killpg(procs[0].pid, signal.SIGINT)
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        codes = [proc.wait(30) for proc in procs]
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    outputs = [log.read_text() for log in logs]
    assert codes == [0, 0], outputs
    for output in outputs:
        for sign in ("terminate called", "Traceback", "KeyboardInterrupt", "Failed to publish"):
            assert sign not in output, output


# -- the agent node in this process, its callbacks called directly ----------------------

LINE = EnvDescription(2, [0.0], [4.0], 1.0, 2.0, True, False, "line")
STRAY = EnvDescription(3, [0.0] * 3, [1.0] * 3, 1.0, 1.0, True, False, "intruder")


class Lines:
    """A logger that keeps each line as (level, text)."""

    def __init__(self):
        self.lines = []

    def __getattr__(self, level):
        return lambda text: self.lines.append((level, text))

    def count(self, pattern):
        return sum(bool(re.search(pattern, text)) for _, text in self.lines)


@pytest.fixture
def in_process():
    """Build AgentNodes, each logging into its ``log`` (Lines) and keeping its ``infos``.

    The parameters of the first call hold for every node (they are the context's).
    """
    from rl_agent.nodes.agent_node import AgentNode

    made = []

    def make(**params):
        if not made:
            rclpy.init(args=ros_args(**params))
        node = AgentNode()
        node.log = Lines()
        node.get_logger = lambda: node.log
        node.infos = []
        node._info_pub.publish = node.infos.append  # noqa: SLF001
        made.append(node)
        return node

    yield make
    for node in made:
        if node.agent is not None:
            node.destroy_node()
    rclpy.try_shutdown()


def seed(features, value=1.0):
    return RLEnvSeedExperience(from_state=[value] * features, action=0,
                               to_state=[value] * features)


def state(*values, reward=0.0, terminal=False):
    return RLStateReward(state=list(values), reward=reward, terminal=terminal)


@pytest.mark.parametrize("save", [False, True])
def test_a_stray_description_is_not_taken_when_the_served_env_pauses(in_process, tmp_path,
                                                                       save):
    node = in_process(agent="qlearner", env_timeout=1.0,
                      **({"save_path": str(tmp_path / "save")} if save else {}))
    node._on_description(description_to_msg(LINE))
    node._on_state(state(1.0))
    agent = node.agent
    node._on_description(description_to_msg(STRAY))  # one foreign description
    for _ in range(1000):  # and its (or anyone's) seeds, one line each
        node._on_seed(seed(3))
    node._on_state(state(2.0, reward=-1.0))  # the served env goes on
    node._last_state_at -= 10  # then pauses for longer than env_timeout
    node._on_timer()
    node._on_state(state(3.0, reward=-1.0))
    assert node.agent is agent and node.description.title == "line" and node.actions == 3
    assert node.log.count("refused a different description") == 1
    assert node.log.count("seed experience") == 1000, node.log.lines[-3:]


def test_a_description_is_taken_once_a_state_that_fits_it_comes(in_process):
    node = in_process(agent="qlearner", env_timeout=1.0)
    node._on_description(description_to_msg(LINE))
    node._on_state(state(1.0))
    node._last_state_at -= 10  # the served env is silent
    node._on_description(description_to_msg(STRAY))  # a description alone: not taken
    node._on_timer()
    assert node.description.title == "line"
    node._on_state(state(0.5, 0.5, 0.5))  # its env is there: taken by the timer
    node._on_timer()
    assert node.description.title == "intruder" and node.actions == 1
    assert node.log.count(r"switched from 'line' \(no state for 1\d\.\d s\) to 'intruder'") == 1


def test_a_switch_learns_the_new_envs_seeds_and_drops_the_others_with_one_line(in_process):
    node = in_process(agent="qlearner", env_timeout=1.0)
    node._on_description(description_to_msg(LINE))
    node._on_state(state(1.0))
    node._last_state_at -= 10
    for _ in range(5):
        node._on_seed(seed(2))  # another env's still
    node._on_description(description_to_msg(STRAY))
    node._on_seed(seed(3))  # the new env's
    node._on_state(state(0.5, 0.5, 0.5))
    node._on_timer()
    assert node.description.title == "intruder" and node.actions == 1
    assert len(node._seen_seeds) == 1  # noqa: SLF001 (the new env's seed, learnt)
    assert node.log.count("ignored a seed experience") == 6  # as each came
    assert node.log.count(r"dropped 5 seed experiences that do not fit 'intruder'") == 1
    assert len(node.log.lines) == 6 + 1 + 5, node.log.lines


def test_with_save_path_another_env_is_refused_with_one_line_and_the_agent_goes_on(
    in_process, tmp_path
):
    node = in_process(agent="qlearner", env_timeout=1.0, save_path=str(tmp_path / "save"))
    node._on_description(description_to_msg(LINE))
    node._on_state(state(1.0))
    agent = node.agent
    node._last_state_at -= 10
    node._on_description(description_to_msg(STRAY))
    node._on_state(state(0.5, 0.5, 0.5))
    node._on_timer()  # due, but the save directory holds the line's run
    errors = [text for level, text in node.log.lines if level == "error"]
    assert errors[-1].startswith("cannot switch from 'line' to 'intruder': save_path ")
    assert "holds another run" in errors[-1] and "still serving 'line'" in errors[-1]
    node._on_timer()
    assert node.log.count("cannot switch") == 1
    node._on_state(state(2.0, reward=-1.0))
    assert node.agent is agent and node.store is not None and node.actions == 2


def test_a_resumed_agent_goes_on_numbering_its_episodes(in_process, tmp_path):
    params = dict(agent="qlearner", save_path=str(tmp_path / "save"))
    first = in_process(**params)
    first._on_description(description_to_msg(LINE))
    for _ in range(2):
        first._on_state(state(1.0))
        first._on_state(state(2.0, reward=1.0, terminal=True))
    first._on_state(state(1.0))  # episode 3 under way
    first.destroy_node()
    again = in_process(**params)
    again._on_description(description_to_msg(LINE))
    again._on_state(state(1.0))
    again._on_state(state(2.0, reward=1.0, terminal=True))
    assert [i.episode_number for i in first.infos + again.infos] == [1, 2, 3]
    assert again.log.count(r"^Episode 3 reward: 1 \(1 actions\)$") == 1
