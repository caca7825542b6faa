"""Benchmark: TEXPLORE's real-time threads acting over ROS 2 against the env node.

Starts the env node (``rl-env``, a separate process) on a car velocity task and runs the
agent in this process: a ``ModelBasedAgent`` with ``planner=paralleluct`` (model learning
and UCT in their own threads, each action 1 / actrate after its state arrived, as the
release) behind a minimal rclpy node of this script's own, which speaks the agent node's
protocol (same topics and QoS, EventsExecutor) and timestamps every state and action. The
agent runs here rather than in the agent node so that its threads' figures
(``RealTimeStats``) can be read; episodes end after the release's 100-step cap of the car
tasks (an RLExperimentInfo resets the env). Numba's compiled code is warmed up first on
an in-process copy of the domain (not timed).

For each ``--rates`` value (actions per second), over ``--seconds`` of acting it prints:

- action period (between consecutive actions of one episode): mean, p50, p99, max, and
  its jitter against the period;
- lateness against the deadline (the action handed to ``publish`` minus the state's
  arrival minus the period): p50, p99, max, and the deadlines missed by more than
  ``--tolerance-ms``; the same measured when ``publish`` returned, and the duration of
  the ``publish`` call (middleware and scheduler: the env node, woken by the action,
  may run on this core before the call returns);
- state -> action latency (callback entry to the action's hand-off): p50, p99;
- planning thread: rollouts per second of wall clock and of search time; model updates
  per second and their mean and max duration;
- CPU share (CPU seconds / wall seconds) of the planning, model-learning and acting
  (executor) threads, of this whole process and of the env node's process;
- RSS of this process after the warm-up and at the end;
- the sequential planner on the same model: the same UCT (tables and final model), with
  the threads stopped, run for one period from each of the last ``--compare-states``
  visited states; its rollouts per second against the planning thread's over the last
  ``--window`` seconds (a flattering comparison for the sequential side: its model no
  longer changes, so its cached predictions stay valid);
- the sequential agent (``uct``) learning as it goes, in process, for as many steps
  (at most ``--compare-steps``): its rollouts per planning second against the planning
  thread's per search second.

Prints figures only; asserts nothing. Run in the workspace environment::

    python tests/bench/realtime_bench.py --rates 10,50 --seconds 600
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from rl_agent.agents.model_based import ModelBasedAgent
from rl_agent.registry import make_agent
from rl_common import EnvDescription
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
from rl_common.testing import executable, isolate_ros
from rl_env import make
from rl_msgs.msg import (
    RLAction,
    RLEnvDescription,
    RLEnvSeedExperience,
    RLExperimentInfo,
    RLStateReward,
)

#: The release's step cap of the car tasks.
CAP = 100


def agent_options(args: argparse.Namespace, rate: float) -> dict:
    """Return the options over texplore's preset: the car as docs/benchmarks.md, real time."""
    bins = ",".join(str(b) for b in make(args.env, seed=0).planner_bins)
    return {"model": args.model, "history": args.history, "bins": bins,
            "planner": "paralleluct", "actrate": rate, "seed": args.seed, "nice": args.nice}


def rss_mb(pid: int | str = "self") -> float:
    """Return the resident set size of process ``pid`` in MB (from /proc)."""
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc status")


def cpu_seconds(pid: int) -> float:
    """Return the user + system CPU seconds of process ``pid`` (from /proc)."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def warm_up(args: argparse.Namespace, rate: float, steps: int = 40) -> None:
    """Compile the agent's numba code on an in-process copy of the domain (not timed)."""
    env = make(args.env, seed=0)
    with make_agent("texplore", env.description, **agent_options(args, rate)) as agent:
        agent.seed_with(env.seed_experiences())
        action = agent.first_action(env.sensation())
        for _ in range(steps):
            action = agent.next_action(env.apply(action), env.sensation())
        agent._realtime.drain(timeout=600)  # noqa: SLF001 (every update compiled and done)


@dataclass
class Record:
    """What the bench node saw: per published action, its state's arrival and its publish."""

    arrivals: list[float] = field(default_factory=list)
    handoffs: list[float] = field(default_factory=list)  # publish called
    publishes: list[float] = field(default_factory=list)  # publish returned
    steps: list[int] = field(default_factory=list)  # the action's step within its episode
    visited: list[tuple[np.ndarray, tuple[int, ...]]] = field(default_factory=list)
    episodes: list[float] = field(default_factory=list)


class BenchAgent(Node):
    """The agent's side of the protocol, timed, for one agent built on the description."""

    def __init__(self, options: dict) -> None:
        super().__init__("rl_agent")
        self.options = options
        self.agent: ModelBasedAgent | None = None
        self.description: EnvDescription | None = None
        self.seeds: list = []
        self.pending: RLStateReward | None = None
        self.record = Record()
        self.step = 0
        self.reward = 0.0
        self.history: list[int] = []
        self.acting = False  # True once the first action went out
        self._action_pub = self.create_publisher(RLAction, ACTION_TOPIC, stream_qos())
        self._info_pub = self.create_publisher(RLExperimentInfo, EXPERIMENT_INFO_TOPIC,
                                               stream_qos())
        self.create_subscription(RLEnvDescription, DESCRIPTION_TOPIC, self._on_description,
                                 stream_qos(1))
        self.create_subscription(RLEnvSeedExperience, SEED_TOPIC, self._on_seed,
                                 stream_qos(SEED_QUEUE_DEPTH))
        self.create_subscription(RLStateReward, STATE_REWARD_TOPIC, self._on_state,
                                 stream_qos())

    def _on_description(self, msg: RLEnvDescription) -> None:
        if self.agent is not None:
            return
        self.description = msg_to_description(msg)
        self.agent = make_agent("texplore", self.description, **self.options)
        if self.seeds:
            self.agent.seed_with(self.seeds)
        if self.pending is not None:
            self._on_state(self.pending)

    def _on_seed(self, msg: RLEnvSeedExperience) -> None:
        if self.agent is None:
            self.seeds.append(msg_to_experience(msg))
        else:
            self.agent.seed_with([msg_to_experience(msg)])

    def _on_state(self, msg: RLStateReward) -> None:
        arrival = time.perf_counter()
        if self.agent is None:
            self.pending = msg
            return
        state, reward, terminal = msg_to_state_reward(msg)
        if self.step == 0:
            action = self.agent.first_action(state)
            self.history = []
        else:
            self.reward += reward
            if terminal or self.step == CAP:
                if terminal:
                    self.agent.last_action(reward)
                else:
                    self.agent.next_action(reward, state)  # learn; the cap ends the episode
                self.record.episodes.append(self.reward)
                self._info_pub.publish(experiment_info_to_msg(len(self.record.episodes),
                                                              self.reward, self.step))
                self.step, self.reward = 0, 0.0
                return
            action = self.agent.next_action(reward, state)
        message = action_to_msg(action)
        handoff = time.perf_counter()
        self._action_pub.publish(message)
        published = time.perf_counter()
        self.acting = True
        self.step += 1
        r = self.record
        r.arrivals.append(arrival)
        r.handoffs.append(handoff)
        r.publishes.append(published)
        r.steps.append(self.step)
        r.visited.append((state, tuple(self.history)))
        del r.visited[:-1000]
        k = self.agent.history_length
        self.history = (self.history + [action])[-k:] if k else []


def percentiles(values: np.ndarray, scale: float = 1e3) -> str:
    """Return 'mean p50 p99 max' of ``values`` times ``scale``, formatted."""
    v = np.asarray(values) * scale
    return (f"mean {v.mean():.2f} p50 {np.percentile(v, 50):.2f} "
            f"p99 {np.percentile(v, 99):.2f} max {v.max():.2f}")


def sequential_rate(agent: ModelBasedAgent, visited: list, period: float) -> tuple[float, float]:
    """Return the rollouts per wall second and per CPU second of the agent's own UCT.

    The threads are stopped first; the planner keeps its tables and its last model and
    plans ``period`` seconds from each state of ``visited``, alone.
    """
    agent.close()
    planner = agent.planner
    planner.max_time = period
    rollouts, wall, cpu = 0, 0.0, 0.0
    for state, history in visited:
        w0, c0 = time.perf_counter(), time.thread_time()
        planner.best_action(state, history)
        wall += time.perf_counter() - w0
        cpu += time.thread_time() - c0
        rollouts += planner.last_rollouts
    return rollouts / wall, rollouts / max(cpu, 1e-9)


def sequential_agent_rate(args: argparse.Namespace, rate: float, steps: int) -> float:
    """Return the rollouts per planning second of the sequential agent (``uct``) at ``rate``.

    The same options with ``planner=uct``, in process on the same domain (100-step
    episodes): each step trains the model, then plans 1 / rate seconds; the model changes
    as it learns, as in the threaded run.
    """
    env = make(args.env, seed=0)
    options = {**agent_options(args, rate), "planner": "uct"}
    agent = make_agent("texplore", env.description, **options)
    agent.seed_with(env.seed_experiences())
    rollouts, planning = 0, 0.0
    for step in range(steps):
        if step % CAP == 0:
            env.reset()
            action = agent.first_action(env.sensation())
            continue
        reward = env.apply(action)
        start = time.perf_counter()
        agent._learn(reward, env.sensation(), False)  # noqa: SLF001 (time the planning apart)
        t0 = time.perf_counter()
        action = agent._act(env.sensation(), start)  # noqa: SLF001
        planning += time.perf_counter() - t0
        rollouts += agent.planner.last_rollouts
    return rollouts / planning


def run(args: argparse.Namespace, rate: float) -> None:
    """Run the env node and the timed agent at ``rate`` actions per second; print figures."""
    period = 1.0 / rate
    warm_up(args, rate)
    rclpy.init()
    node = BenchAgent(agent_options(args, rate))
    executor = EventsExecutor()
    executor.add_node(node)
    env = subprocess.Popen([executable("rl_env", "env"), "--ros-args", "-p", f"env:={args.env}",
                            "-p", "seed:=0", "--log-level", "warn"])
    samples = []  # (wall time, RealTimeStats) every second
    try:
        deadline = time.monotonic() + 60
        while not node.acting:
            if time.monotonic() > deadline or env.poll() is not None:
                raise SystemExit("no action within 60 s: is the env node running?")
            executor.spin_once(timeout_sec=0.05)
        rss0 = rss_mb()
        env_cpu0 = cpu_seconds(env.pid)
        wall0, proc0, act0 = time.perf_counter(), time.process_time(), time.thread_time()
        stats0 = node.agent._realtime.stats  # noqa: SLF001
        first = len(node.record.publishes)
        next_sample = wall0
        while time.perf_counter() - wall0 < args.seconds:
            executor.spin_once(timeout_sec=0.05)
            now = time.perf_counter()
            if now >= next_sample:
                samples.append((now, node.agent._realtime.stats))  # noqa: SLF001
                next_sample += 1.0
        wall = time.perf_counter() - wall0
        proc, act = time.process_time() - proc0, time.thread_time() - act0
        stats = node.agent._realtime.stats  # noqa: SLF001
        env_cpu = cpu_seconds(env.pid) - env_cpu0
        rss1 = rss_mb()
    finally:
        env.terminate()
        env.wait(30)
    agent = node.agent
    r = node.record
    arrivals = np.array(r.arrivals[first:])
    handoffs = np.array(r.handoffs[first:])
    publishes = np.array(r.publishes[first:])
    steps = np.array(r.steps[first:])
    consecutive = steps[1:] == steps[:-1] + 1  # not across an episode's reset
    periods = np.diff(handoffs)[consecutive]
    lateness = handoffs - arrivals - period
    returned = publishes - arrivals - period
    latency = handoffs - arrivals
    updates = stats.updates - stats0.updates
    durations = np.array(stats.update_seconds[-updates:] if updates else ())
    rollouts = stats.rollouts - stats0.rollouts
    plan_seconds = stats.plan_seconds - stats0.plan_seconds
    window = [s for s in samples if s[0] >= samples[-1][0] - args.window] if samples else []
    late_rate = ((window[-1][1].rollouts - window[0][1].rollouts)
                 / max(window[-1][0] - window[0][0], 1e-9)) if len(window) > 1 else float("nan")
    node.destroy_node()
    rclpy.try_shutdown()

    tol = args.tolerance_ms / 1e3
    print(f"== {args.env} at {rate:g} Hz (period {period * 1e3:.1f} ms), {wall:.0f} s, "
          f"{len(publishes)} actions, {len(r.episodes)} episodes ended; load "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"action period ms: {percentiles(periods)}; jitter (period - {period * 1e3:.0f} ms) "
          f"p99 {np.percentile(np.abs(periods - period), 99) * 1e3:.2f} "
          f"max {np.abs(periods - period).max() * 1e3:.2f}")
    print(f"lateness vs deadline ms: {percentiles(lateness)}; missed (> {args.tolerance_ms:g} "
          f"ms late): {int((lateness > tol).sum())} of {lateness.size}")
    print(f"the same when publish returned ms: {percentiles(returned)}; missed "
          f"{int((returned > tol).sum())}; publish call ms: {percentiles(publishes - handoffs)}")
    print(f"state->action latency ms: p50 {np.percentile(latency, 50) * 1e3:.2f} "
          f"p99 {np.percentile(latency, 99) * 1e3:.2f}")
    print(f"planning thread: {rollouts / wall:.0f} rollouts/s of wall clock, "
          f"{rollouts / max(plan_seconds, 1e-9):.0f} per search second; last {args.window:g} s: "
          f"{late_rate:.0f}/s")
    if updates:
        print(f"model updates: {updates / wall:.2f}/s, duration ms mean "
              f"{durations.mean() * 1e3:.2f} max {durations.max() * 1e3:.2f}; "
              f"{stats.changes - stats0.changes} changed the model")
    else:
        print("model updates: none")
    print(f"CPU share: planning {(stats.planner_cpu - stats0.planner_cpu) / wall:.2f}, "
          f"model learning {(stats.learner_cpu - stats0.learner_cpu) / wall:.2f}, acting "
          f"(executor) {act / wall:.2f}, this process {proc / wall:.2f}, env node "
          f"{env_cpu / wall:.2f}")
    print(f"RSS MB: {rss0:.1f} at start, {rss1:.1f} at end", flush=True)
    agent._realtime.close(timeout=3600)  # noqa: SLF001 (a long update under way ends first)
    seq_wall, seq_cpu = sequential_rate(agent, r.visited[-args.compare_states:], period)
    seq_agent = sequential_agent_rate(args, rate, min(len(publishes), args.compare_steps))
    print(f"sequential UCT on the same model and tables ({len(r.visited[-args.compare_states:])} "
          f"states x {period * 1e3:.0f} ms): {seq_wall:.0f} rollouts/s ({seq_cpu:.0f} per CPU "
          f"s); planning thread / sequential = {late_rate / seq_wall:.2f}")
    print(f"sequential agent (uct, in process, {min(len(publishes), args.compare_steps)} steps "
          f"learning as it goes): {seq_agent:.0f} rollouts per planning second; planning "
          f"thread (whole run, per search second) / sequential agent = "
          f"{rollouts / max(plan_seconds, 1e-9) / seq_agent:.2f}")
    sys.stdout.flush()


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser (every flag has a help text)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="car2to5",
                        help="the car velocity task the env node serves (default car2to5)")
    parser.add_argument("--rates", default="10,50",
                        help="actions per second (actrate) to run, comma-separated")
    parser.add_argument("--seconds", type=float, default=600.0,
                        help="seconds of acting timed at each rate (default 600)")
    parser.add_argument("--model", default="m5tree", help="the agent's model (default m5tree)")
    parser.add_argument("--history", type=int, default=2,
                        help="past actions in the model's inputs (default 2)")
    parser.add_argument("--seed", type=int, default=1, help="the agent's seed")
    parser.add_argument("--nice", type=int, default=10,
                        help="added to the planning thread's niceness (the agent option "
                             "nice; default 10, as the agent's)")
    parser.add_argument("--tolerance-ms", type=float, default=2.0,
                        help="an action later than this past its deadline misses it")
    parser.add_argument("--window", type=float, default=60.0,
                        help="seconds at the end over which the planning rate is compared")
    parser.add_argument("--compare-states", type=int, default=100,
                        help="visited states the sequential planner plans from")
    parser.add_argument("--compare-steps", type=int, default=600,
                        help="steps of the sequential agent run for its planning rate "
                             "(at most as many as the threaded run took)")
    return parser


def main() -> None:
    """Parse the command line and run each rate."""
    args = build_parser().parse_args()
    rates = [float(r) for r in args.rates.split(",")]
    if any(r <= 0 for r in rates) or args.seconds <= 0:
        raise SystemExit("rates and seconds must be positive")
    isolate_ros()
    for rate in rates:
        run(args, rate)


if __name__ == "__main__":
    main()
