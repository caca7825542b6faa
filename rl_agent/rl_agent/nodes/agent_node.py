"""The agent node: runs one agent against an env (or a robot) over the rl_msgs protocol.

Run ``ros2 run rl_agent agent --ros-args -p agent:=random -p seed:=1 -p episodes:=10``.
Parameters: ``agent`` (a registry name), ``seed`` (the agent's stream is seeded with
seed + 1, as in the release), ``episodes``, ``steps``, ``max_steps``, the description
parameters (``num_actions`` ... for a bridge that publishes only states), the input checks
(``range_tolerance``, ``env_timeout``), persistence (``save_path``, ``save_period``), plus
every option of the chosen agent. ``agent --help`` lists them all; docs/protocol.md has
the rules this node follows.

The options are checked when the node starts (:func:`rl_agent.registry.check_agent`), so
a bad one stops it at once with one line and exit code 2. The agent is built when the
environment's description arrives (or at once from the description parameters). Seeds and
a state that arrive before the description are kept and used once the agent exists (ROS 2
does not order messages across topics). Each state message is answered with an action on
``rl_agent/rl_action``; a terminal one (or the one after ``max_steps`` actions) with an
RLExperimentInfo instead, after which the env resets and sends the next episode's start
state. A message that does not fit the environment is rejected with a log line and changes
nothing.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

try:  # Ctrl-C before run_node handles signals (ros2 launch ending at once): one line
    import textwrap
    import time
    from collections.abc import Callable
    from dataclasses import replace
    from typing import Any

    import numpy as np
    import rclpy
    from rclpy.node import Node

    from rl_agent.agents.model_based import ModelBasedAgent
    from rl_agent.agents.persistence import Restored, SaveDirectory
    from rl_agent.realtime import RealTimeStats
    from rl_agent.registry import AGENTS, agent_options, check_agent, make_agent
    from rl_agent.warmup import warm_up_agent
    from rl_common import Agent, EnvDescription, Experience
    from rl_common.options import OptionSpec, describe, describe_shared
    from rl_common.ros import (
        ACTION_TOPIC,
        DESCRIPTION_TOPIC,
        EXPERIMENT_INFO_TOPIC,
        SEED_QUEUE_DEPTH,
        SEED_TOPIC,
        STATE_REWARD_TOPIC,
        NodeError,
        RuntimeParameter,
        accept_runtime_parameters,
        action_to_msg,
        declare_array,
        declare_options,
        experiment_info_to_msg,
        msg_to_description,
        msg_to_experience,
        msg_to_state_reward,
        reject_unknown_parameters,
        run_node,
        stream_qos,
    )
    from rl_msgs.msg import (
        RLAction,
        RLEnvDescription,
        RLEnvSeedExperience,
        RLExperimentInfo,
        RLStateReward,
    )
except KeyboardInterrupt:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C comes twice under launch
    print(f"{Path(sys.argv[0]).name}: interrupted while starting", file=sys.stderr)
    sys.exit(0)  # as after a Ctrl-C later on (run_node)

#: Seconds between progress lines within one episode.
PROGRESS_SECONDS = 5.0
#: The node's own parameters; the agent's options follow from the chosen agent.
PARAMETERS = {
    "agent": OptionSpec("agent", str, "random", help="the agent, by name (see below)."),
    "seed": OptionSpec(
        "seed", int, 1, help="the run's seed; the agent's random stream gets seed + 1."
    ),
    "episodes": OptionSpec(
        "episodes", int, 0, help="stop after this many episodes (0: no limit)."
    ),
    "steps": OptionSpec(
        "steps", int, 0,
        help="stop after this many actions in all (0: no limit); ends a domain that never "
        "ends.",
    ),
    "max_steps": OptionSpec(
        "max_steps", int, 0,
        help="end an episode after this many actions as the experiment runner does (the "
        "last step is learnt as a truncation, its action not taken); not needed with the "
        "env node, which marks its own cap's last state truncated (0: no cap).",
    ),
    "range_tolerance": OptionSpec(
        "range_tolerance", float, 100.0,
        help="reject a state or reward beyond the described range by more than this many "
        "times the range's width (at least 1).",
    ),
    "env_timeout": OptionSpec(
        "env_timeout", float, 2.0,
        help="seconds without a state after which a different description (another or a "
        "restarted env) is taken, once a state that fits it came; before that it is refused.",
    ),
    "save_path": OptionSpec(
        "save_path", str, "",
        help="directory of the crash-safe experience log and the saved agent; a restart "
        "with the same directory, agent, options and environment resumes its learning and "
        "episode numbers; another environment is then refused ('': none).",
    ),
    "save_period": OptionSpec(
        "save_period", float, 60.0,
        help="seconds between saves of the learned state to save_path (0: at shutdown only).",
    ),
}
#: The parameters that describe the environment instead of its description message.
DESCRIPTION_PARAMETERS = {
    "num_actions": OptionSpec(
        "num_actions", int, 0,
        help="the environment's actions: with it (and min_state, max_state) the description "
        "comes from these parameters and description messages are ignored (0: from the "
        "rl_env_description topic).",
    ),
    "max_reward": OptionSpec("max_reward", float, 1.0, help="largest one-step reward."),
    "reward_range": OptionSpec(
        "reward_range", float, 1.0, help="largest minus smallest one-step reward."
    ),
    "episodic": OptionSpec("episodic", bool, True, help="the task has terminal states."),
    "stochastic": OptionSpec(
        "stochastic", bool, True, help="transitions or rewards are random."
    ),
    "title": OptionSpec("title", str, "bridge", help="the environment's name, for logs."),
}
#: Float-array parameters of the description (no default), with their meaning.
DESCRIPTION_ARRAYS = {
    "min_state": "minimum of each state feature (with num_actions).",
    "max_state": "maximum of each state feature (with num_actions).",
}


#: The node's defaults that differ from the agent's own: a node runs for hours, so it caps
#: the experiences the model learns from (its memory and update cost grow with them; about
#: 33 minutes at 10 Hz; docs/agents.md gives the memory per experience). 0 lifts the cap.
NODE_DEFAULTS = {"max_experiences": 20_000}


def options_of(name: str) -> dict[str, OptionSpec]:
    """Return the options of agent ``name`` that are node parameters (``seed`` is the node's).

    Defaults are the agent's, but for :data:`NODE_DEFAULTS`.

    Raises:
        ValueError: if ``name`` is not registered.
    """
    return {
        k: replace(v, default=NODE_DEFAULTS[k]) if k in NODE_DEFAULTS else v
        for k, v in agent_options(name).items()
        if k != "seed"
    }


def usage(prog: str = "agent") -> str:
    """Return the ``--help`` text: every parameter, its type, default and meaning."""

    def block(entries: list[str]) -> str:
        return "\n".join(
            textwrap.fill(e, 88, initial_indent="  ", subsequent_indent="      ")
            for e in entries
        )

    shared = {name: options_of(name) for name in AGENTS}
    names = [f"{name:12} {spec.summary}" for name, spec in AGENTS.items()]
    arrays = [f"{name} (float array, no default): {text}"
              for name, text in DESCRIPTION_ARRAYS.items()]
    return "\n".join([
        f"usage: {prog} [-h] [--ros-args (-p NAME:=VALUE | --params-file FILE) ...]",
        "",
        "The agent node: runs one agent against the env node (or a robot) over the rl_msgs",
        "topics (docs/protocol.md). It is set by ROS parameters after --ros-args; any other",
        "argument is an error. Bad options stop it at start: one line, exit code 2. Exit",
        "codes: 0 done (episodes or steps reached, or stopped by SIGINT/SIGTERM), 2 bad",
        "options. At run time, episodes, steps, max_steps, range_tolerance, env_timeout and",
        "save_period can be set (ros2 param set); every other parameter is read-only.",
        "",
        "parameters:",
        block([describe(spec) for spec in PARAMETERS.values()]),
        "",
        "the environment's description, for a bridge that publishes none:",
        block([describe(spec) for spec in DESCRIPTION_PARAMETERS.values()] + arrays),
        "",
        "options of the agents (parameters too):",
        block(describe_shared(shared, "agent")),
        "",
        "agents (agent):",
        block(names),
    ])


def same_description(a: EnvDescription, b: EnvDescription) -> bool:
    """Return True if ``a`` and ``b`` describe the same environment, field by field."""
    return (
        a.num_actions == b.num_actions
        and np.array_equal(a.min_state, b.min_state)
        and np.array_equal(a.max_state, b.max_state)
        and (a.max_reward, a.reward_range, a.episodic, a.stochastic, a.title)
        == (b.max_reward, b.reward_range, b.episodic, b.stochastic, b.title)
    )


def misfit(
    description: EnvDescription, state: np.ndarray, reward: float, tolerance: float
) -> str:
    """Return why ``state`` and ``reward`` do not fit ``description``, or "" if they do.

    A value fits if it lies within its described range widened on each side by
    ``tolerance`` times the range's width (a width under 1 counts as 1).
    """
    d = description
    if state.size != d.num_states:
        return f"{state.size} features; the environment has {d.num_states}"
    slack = tolerance * np.maximum(d.max_state - d.min_state, 1.0)
    outside = np.flatnonzero((state < d.min_state - slack) | (state > d.max_state + slack))
    if outside.size:
        i = int(outside[0])
        return (
            f"feature {i} is {state[i]:g}, outside [{d.min_state[i]:g}, {d.max_state[i]:g}] "
            f"by more than range_tolerance {tolerance:g} x its width"
        )
    slack = tolerance * max(d.reward_range, 1.0)
    if not d.min_reward - slack <= reward <= d.max_reward + slack:
        return (
            f"reward {reward:g} is outside [{d.min_reward:g}, {d.max_reward:g}] by more than "
            f"range_tolerance {tolerance:g} x its width"
        )
    return ""


def _non_negative(name: str) -> Callable[[Any], None]:
    def check(value: Any) -> None:
        if not value >= 0:  # also NaN (coerce refuses it first)
            raise ValueError(f"{name} must be >= 0, got {value}")

    return check


class AgentNode(Node):
    """Feeds states and rewards to an agent and publishes its actions."""

    def __init__(self) -> None:
        super().__init__("rl_agent")
        own = declare_options(self, {"agent": PARAMETERS["agent"]}, "the agent node")
        self.agent_name = own["agent"]
        specs = options_of(self.agent_name)
        runtime_names = ("episodes", "steps", "max_steps", "range_tolerance", "env_timeout",
                         "save_period")
        own.update(declare_options(self, {k: PARAMETERS[k] for k in ("seed", "save_path")},
                                   "the agent node"))
        own.update(declare_options(self, {k: PARAMETERS[k] for k in runtime_names},
                                   "the agent node", read_only=False))
        for name in runtime_names:
            _non_negative(name)(own[name])
        self.seed, self.save_path = own["seed"], own["save_path"]
        self.max_episodes, self.max_steps = own["episodes"], own["steps"]
        self.episode_cap, self.tolerance = own["max_steps"], own["range_tolerance"]
        self.env_timeout, self.save_period = own["env_timeout"], own["save_period"]
        fixed = self._declare_description()
        self.options = declare_options(self, specs, f"agent {self.agent_name!r}")
        reject_unknown_parameters(self)
        check_agent(self.agent_name, **self.options)
        self._accept_runtime_parameters()
        seconds = warm_up_agent(self.agent_name, self.options)  # not during episode 1
        self.get_logger().info(
            f"agent {self.agent_name!r}: compiled its code in {seconds:.1f} s before "
            "subscribing (numba: a minute or more on the first run after a build, then cached)"
        )

        self.agent: Agent | None = None
        self.description: EnvDescription | None = None
        self.store: SaveDirectory | None = None
        self._thread_stats: RealTimeStats | None = None  # at the last episode's end
        self._from_parameters = fixed is not None
        # what did not fit the served env since its last state: maybe a successor's
        self._candidate: EnvDescription | None = None  # a different description
        self._pending_seeds: list[Experience] = []
        self._pending_state: RLStateReward | None = None
        self._seen_seeds: set[bytes] = set()
        self._last_state_at = time.monotonic()  # the served env's last state, answered
        self._prev_state: np.ndarray | None = None
        self._prev_action = 0
        self.episode = self._first_episode = 1
        self.episode_reward = 0.0
        self.actions = 0
        self.total_actions = 0
        self._reported_at = time.monotonic()
        self._saved_at = time.monotonic()

        self._action_pub = self.create_publisher(RLAction, ACTION_TOPIC, stream_qos())
        self._info_pub = self.create_publisher(
            RLExperimentInfo, EXPERIMENT_INFO_TOPIC, stream_qos()
        )
        # volatile subscriptions match volatile (bridge) and transient-local (env node)
        # publishers; the env node re-sends what a late subscriber missed
        self.create_subscription(
            RLEnvDescription, DESCRIPTION_TOPIC, self._on_description, stream_qos(1)
        )
        self.create_subscription(
            RLEnvSeedExperience, SEED_TOPIC, self._on_seed, stream_qos(SEED_QUEUE_DEPTH)
        )
        # depth 10: a state another publisher sends must not displace the env's (a wedge)
        self.create_subscription(RLStateReward, STATE_REWARD_TOPIC, self._on_state, stream_qos())
        self.create_timer(0.25, self._on_timer)
        if fixed is not None:
            self._adopt(fixed)
        else:
            self.get_logger().info(f"agent {self.agent_name!r} waiting for an environment")

    def _declare_description(self) -> EnvDescription | None:
        """Declare the description parameters; return their description if num_actions is set.

        Raises:
            ValueError: if num_actions is set without both arrays, or they are invalid.
        """
        values = declare_options(self, DESCRIPTION_PARAMETERS, "the agent node")
        arrays = {name: declare_array(self, name, text)
                  for name, text in DESCRIPTION_ARRAYS.items()}
        if values["num_actions"] == 0:
            return None
        if arrays["min_state"] is None or arrays["max_state"] is None:
            raise ValueError("num_actions needs min_state and max_state (float arrays)")
        return EnvDescription(
            num_actions=values["num_actions"],
            min_state=np.asarray(arrays["min_state"], dtype=np.float64),
            max_state=np.asarray(arrays["max_state"], dtype=np.float64),
            **{k: values[k] for k in ("max_reward", "reward_range", "episodic", "stochastic",
                                      "title")},
        )

    def _accept_runtime_parameters(self) -> None:
        def setter(attr: str) -> Callable[[Any], None]:
            return lambda value: setattr(self, attr, value)

        attrs = {"episodes": "max_episodes", "steps": "max_steps", "max_steps": "episode_cap",
                 "range_tolerance": "tolerance", "env_timeout": "env_timeout",
                 "save_period": "save_period"}
        accept_runtime_parameters(
            self,
            {name: RuntimeParameter(PARAMETERS[name], _non_negative(name), setter(attr))
             for name, attr in attrs.items()},
            "the agent node",
        )

    # -- the environment --------------------------------------------------------------

    def _silence(self) -> float:
        """Return the seconds since the served env's last state was answered."""
        return time.monotonic() - self._last_state_at

    def _on_description(self, msg: RLEnvDescription) -> None:
        try:
            description = msg_to_description(msg)
        except ValueError as exc:
            self.get_logger().error(f"ignored an invalid environment description: {exc}")
            return
        current = self.description
        if current is not None and same_description(description, current):
            return  # the env re-announced itself (a late subscriber, or a restart)
        if self._from_parameters:
            self.get_logger().warning(
                f"ignored the description of {description.title!r}: the environment is "
                "described by this node's parameters (num_actions ...)"
            )
        elif current is None:
            self._adopt(description)
        else:
            if self._candidate is None or not same_description(description, self._candidate):
                self.get_logger().warning(
                    f"refused a different description ({description.title!r}: "
                    f"{description.num_actions} actions, {description.num_states} features) "
                    f"while serving {current.title!r}; taken only once {current.title!r} has "
                    f"sent no state for env_timeout {self.env_timeout:g} s and a state that "
                    "fits the new one came"
                )
            self._candidate = description

    def _successor(self) -> EnvDescription | None:
        """Return the description to switch to now, or None.

        It is the different description that came since the served env's last state, if
        a state that fits it came too (its env is there) and the served env has sent no
        state for env_timeout seconds.
        """
        candidate, msg = self._candidate, self._pending_state
        if candidate is None or msg is None or self._silence() < self.env_timeout:
            return None
        state, reward, _ = msg_to_state_reward(msg)  # checked as it came
        return None if misfit(candidate, state, reward, self.tolerance) else candidate

    def _on_timer(self) -> None:
        successor = self._successor()
        if successor is not None:
            self._switch(successor)
        if (self.store is not None and self.save_period
                and time.monotonic() - self._saved_at >= self.save_period):
            self._save()

    def _switch(self, description: EnvDescription) -> None:
        """Serve ``description``'s env with a new agent, or say in one line why not."""
        old, new = self.description.title, description.title
        self._candidate = None
        silence = self._silence()
        try:
            built = self._build(description)
        except NodeError as exc:
            self.get_logger().error(
                f"cannot switch from {old!r} to {new!r}: {exc}; still serving {old!r}"
            )
            return
        self.get_logger().warning(
            f"switched from {old!r} (no state for {silence:.1f} s) to {new!r}, which sends "
            f"states: a fresh agent (what was learnt in {old!r} is not carried over)"
        )
        self._serve(description, *built)

    def _adopt(self, description: EnvDescription) -> None:
        """Serve the first description.

        Raises:
            NodeError: if the agent cannot act in it or save_path cannot be resumed.
        """
        self._serve(description, *self._build(description))

    def _build(
        self, description: EnvDescription
    ) -> tuple[Agent, SaveDirectory | None, Restored | None]:
        """Return a new agent for ``description``, its save directory, what it restored.

        With save_path, the directory's run is resumed into the agent.

        Raises:
            NodeError: if the agent cannot act in it, or save_path cannot be resumed (it
                holds another run, say).
        """
        try:
            agent = make_agent(self.agent_name, description, seed=self.seed + 1, **self.options)
        except (ValueError, TypeError, OSError) as exc:
            raise NodeError(
                f"agent {self.agent_name!r} cannot act in {description.title!r}: {exc}"
            ) from None
        if not self.save_path:
            return agent, None, None
        options = {**self.options, "seed": self.seed}
        k = agent.history_length if isinstance(agent, ModelBasedAgent) else 0
        store = None
        try:
            store = SaveDirectory(self.save_path, self.agent_name, options, description, k)
            return agent, store, store.restore(agent)
        except (ValueError, OSError) as exc:
            if store is not None:
                store.close()
            agent.close()
            raise NodeError(str(exc)) from None

    def _serve(
        self,
        description: EnvDescription,
        agent: Agent,
        store: SaveDirectory | None,
        restored: Restored | None,
    ) -> None:
        """Serve ``description`` with ``agent`` (closing the one before); play what waits."""
        self._close_agent()
        self.agent, self.store, self.description = agent, store, description
        self._seen_seeds = {_seed_key(e) for e in restored.seeds} if restored else set()
        self._saved_at = time.monotonic()
        self.episode = self._first_episode = (store.episodes if store else 0) + 1
        self.episode_reward, self.actions = 0.0, 0
        self._thread_stats = None
        self._last_state_at = time.monotonic()  # a different description must wait
        if restored and (restored.snapshot or restored.replayed or store.episodes):
            self.get_logger().info(
                f"resumed from {self.save_path!r}: snapshot of {restored.snapshot} "
                f"experiences, {restored.replayed} replayed from the log; episode "
                f"{self.episode} next"
            )
        self.get_logger().info(
            f"environment {description.title!r}: {description.num_actions} actions, "
            f"{description.num_states} features; agent {self.agent_name!r} ready"
        )
        pending, self._pending_seeds = self._pending_seeds, []
        dropped = sum(bool(self._take_seed(seed)) for seed in pending)
        if dropped:
            self.get_logger().warning(
                f"dropped {dropped} seed experiences that do not fit {description.title!r} "
                "(they came before it was taken)"
            )
        if self._pending_state is not None:
            state, self._pending_state = self._pending_state, None
            self._on_state(state)

    # -- seeds and states -------------------------------------------------------------

    def _on_seed(self, msg: RLEnvSeedExperience) -> None:
        try:
            experience = msg_to_experience(msg)
        except ValueError as exc:
            self.get_logger().error(f"ignored an invalid seed experience: {exc}")
            return
        if self.agent is None:
            if len(self._pending_seeds) >= SEED_QUEUE_DEPTH:
                self.get_logger().error(
                    f"ignored a seed experience: {SEED_QUEUE_DEPTH} wait for a description"
                )
                return
            self._pending_seeds.append(experience)
            return
        why = self._take_seed(experience)
        if why:
            self.get_logger().error(f"ignored a seed experience: {why}")
            if (experience.state.size != self.description.num_states
                    and len(self._pending_seeds) < SEED_QUEUE_DEPTH):
                self._pending_seeds.append(experience)  # maybe a successor env's

    def _take_seed(self, experience: Experience) -> str:
        """Learn from a seed once if it fits the environment; return why not, or ""."""
        d = self.description
        e = experience
        why = misfit(d, e.state, e.reward, self.tolerance) or misfit(
            d, e.next_state, e.reward, self.tolerance
        )
        if not why and not 0 <= e.action < d.num_actions:
            why = f"action {e.action} is out of range [0, {d.num_actions})"
        key = _seed_key(e)
        if why or key in self._seen_seeds:  # seen: re-sent (a restart, a late subscriber)
            return why
        self._seen_seeds.add(key)
        learning = self.agent.learning
        if self.store is not None and learning:  # the log holds what was learnt
            self.store.append(e, seed=True)
        self.agent.seed_with([e])
        self._check_cap(learning)
        return ""

    def _on_state(self, msg: RLStateReward) -> None:
        if self.agent is None or self.description is None:
            self._pending_state = msg
            return
        try:
            state, reward, terminal = msg_to_state_reward(msg)
        except ValueError as exc:
            self.get_logger().error(f"ignored an invalid state message: {exc}")
            return
        why = misfit(self.description, state, reward, self.tolerance)
        if why:
            self.get_logger().error(f"ignored a state message: {why}")
            self._pending_state = msg  # maybe a successor env's
            return
        # the served env is alive: what did not fit it is not a successor's
        self._candidate, self._pending_state = None, None
        self._pending_seeds.clear()
        self._step(state, reward, terminal, msg.truncated)
        self._last_state_at = time.monotonic()  # its silence counts from the answer

    def _step(self, state: np.ndarray, reward: float, terminal: bool, cut: bool) -> None:
        """Answer the served env's state (``cut``: the message's truncated flag)."""
        if self.actions == 0:
            if terminal:
                self.get_logger().warning("the start state is terminal; asking for a reset")
                self._info_pub.publish(experiment_info_to_msg(self.episode, 0.0, 0))
                return
            self._act(state, self.agent.first_action(state))
            return
        self.episode_reward += reward
        # a time limit's cut (the env's, or this node's max_steps) is not a terminal state
        truncated = (terminal and cut) or (
            not terminal and bool(self.episode_cap) and self.actions >= self.episode_cap
        )
        experience = Experience(
            self._prev_state, self._prev_action, reward, state, terminal and not truncated
        )
        learning = self.agent.learning
        learnt = self.agent.learnt_count if isinstance(self.agent, ModelBasedAgent) else None
        if truncated:
            self.agent.truncate(reward, state)  # learnt, as in the runner; no action taken
            self._end_episode()
        elif terminal:
            self.agent.last_action(reward)
            self._end_episode()
        else:
            self._act(state, self.agent.next_action(reward, state))
        if self.store is not None and learning:  # after the answer: no fsync in its latency
            if learnt is None:
                self.store.append(experience)
            else:  # what the model learnt, as replay takes it back (see learnt_since)
                for learnt_experience, history in self.agent.learnt_since(learnt):
                    self.store.append(learnt_experience, history=history)
        self._check_cap(learning)

    def _act(self, state: np.ndarray, action: int) -> None:
        """Publish ``action`` for ``state``, unless the steps budget is spent (then stop)."""
        if self.max_steps and self.total_actions >= self.max_steps:
            self.get_logger().info(
                f"stopped after {self.total_actions} actions (steps); episode {self.episode} "
                f"unfinished: reward {self.episode_reward:g} in {self.actions} actions"
            )
            rclpy.try_shutdown(context=self.context)
            return
        self._prev_state, self._prev_action = state, action
        self.actions += 1
        self.total_actions += 1
        self._action_pub.publish(action_to_msg(action))
        now = time.monotonic()
        if now - self._reported_at >= PROGRESS_SECONDS:
            self._reported_at = now
            self.get_logger().info(
                f"episode {self.episode}: {self.actions} actions so far, reward "
                f"{self.episode_reward:g}"
            )

    def _report_threads(self) -> None:
        """Log what a real-time agent's threads did since the last report."""
        stats = self.agent.realtime_stats if isinstance(self.agent, ModelBasedAgent) else None
        if stats is None:
            return
        last, self._thread_stats = self._thread_stats, stats
        rollouts = stats.rollouts - (last.rollouts if last else 0)
        seconds = stats.plan_seconds - (last.plan_seconds if last else 0.0)
        updates = stats.updates - (last.updates if last else 0)
        durations = stats.update_seconds[-updates:] if updates else ()
        timing = (f" (mean {1e3 * sum(durations) / len(durations):.1f} ms, max "
                  f"{1e3 * max(durations):.1f} ms)" if durations else "")
        self.get_logger().info(
            f"threads: {rollouts} rollouts ({rollouts / max(seconds, 1e-9):.0f} per search "
            f"second), {updates} model updates{timing}"
        )

    def _check_cap(self, was_learning: bool) -> None:
        """Log once that the agent stopped learning (its max_experiences reached)."""
        if was_learning and self.agent is not None and not self.agent.learning:
            self.get_logger().warning(
                "learnt from max_experiences experiences: acting on this model from now on, "
                "learning (and logging to save_path) no more"
            )

    def _end_episode(self) -> None:
        self._info_pub.publish(
            experiment_info_to_msg(self.episode, self.episode_reward, self.actions)
        )
        if self.store is not None:  # before the log line: a kill after it numbers on
            self.store.end_episode(self.episode)
        self.get_logger().info(
            f"Episode {self.episode} reward: {self.episode_reward:g} ({self.actions} actions)"
        )
        self._report_threads()
        self._reported_at = time.monotonic()
        ended = self.episode - self._first_episode + 1  # `episodes` counts this process's
        if self.max_episodes and ended >= self.max_episodes:
            self.get_logger().info(f"finished {ended} episodes")
            rclpy.try_shutdown(context=self.context)
        self.episode += 1
        self.episode_reward, self.actions = 0.0, 0

    # -- saving and closing -----------------------------------------------------------

    def _save(self) -> None:
        self._saved_at = time.monotonic()
        if self.store.save(self.agent):
            self.get_logger().info(
                f"saved the agent after {self.store.count} experiences to "
                f"{self.save_path!r}"
            )

    def _close_agent(self) -> None:
        """Save (if save_path is set) and close the agent and its save directory."""
        if self.store is not None:
            self._save()
            self.store.close()
            self.store = None
        if self.agent is not None:
            self.agent.close()
            self.agent = None

    def destroy_node(self) -> None:
        """Save and close the agent (its threads and files), then the node."""
        self._close_agent()
        super().destroy_node()


def _seed_key(experience: Experience) -> bytes:
    """Return the bytes that identify a seed experience (its float32 wire values)."""
    e = experience
    parts = (e.state.astype(np.float32), np.float32(e.reward), e.next_state.astype(np.float32))
    return b"".join(p.tobytes() for p in parts) + np.int64(e.action).tobytes() + bytes(
        [e.terminal]
    )


def main(args: list[str] | None = None) -> None:
    """Run the agent node until Ctrl-C or the last episode (``args``: the command line)."""
    sys.exit(run_node(AgentNode, usage, args))


if __name__ == "__main__":
    main()
