"""Hypothesis drives both nodes, built in this process, with generated messages and parameters.

Each node is built as its executable builds it (its ROS parameters from the command line).
Its subscription callbacks get what DDS would deliver (each message serialized and
deserialized: float32 and int32 fields, any length; NaN, infinities, 3.4e38, empty, wrong
lengths, floods), its parameter services what ``ros2 param set`` sends (any name, any
ParameterValue type and value). After each message and each parameter request: no
exception escaped (in the node's process it would have ended the node), a rejected input
got exactly one log line and an accepted one an answer (or was learnt) and no such line,
and what the node does matches docs/protocol.md (the stray-description rule, the cap of an
episode, parameters taken whole or refused whole). After each event (a message, a run or
a flood of them, a pause of the served env, another env appearing) and each request, a
good probe (a state of the served env for the agent, a valid action for the env) is
answered at once. The runs are derandomized: CI sees the same examples every time.

Last, what the fuzzing found (each fails on the code before its fix), floods of 10,000
messages, and a Ctrl-C while a node still imports.
"""
from __future__ import annotations

import math
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import rclpy
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message

from rl_agent.nodes import agent_node
from rl_agent.nodes.agent_node import AgentNode, misfit, same_description
from rl_common import EnvDescription
from rl_common.experience import MAX_ACTIONS
from rl_common.ros import (
    DESCRIPTION_TOPIC,
    SEED_QUEUE_DEPTH,
    SEED_TOPIC,
    STATE_REWARD_TOPIC,
    description_to_msg,
    msg_to_description,
    msg_to_experience,
)
from rl_common.testing import executable
from rl_env.nodes.env_node import RESEND_BOUNDS, EnvNode
from rl_msgs.msg import (
    RLAction,
    RLEnvDescription,
    RLEnvSeedExperience,
    RLExperimentInfo,
    RLStateReward,
)

#: Reproducible in CI: the same examples every run, none kept between runs. A failing
#: example is reported as it came, not shrunk: shrinking examples this long takes minutes.
FUZZ = settings(
    deadline=None, derandomize=True, database=None, phases=[Phase.explicit, Phase.generate],
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
#: Seconds a node may take to answer a probe (it answers at once; a loaded CI machine).
PROBE_DEADLINE = 2.0
#: The agent node's env_timeout in these tests: long, so that only a test's pause counts.
ENV_TIMEOUT = 1000.0
#: The environment the agent serves at the start of an example.
BASE = EnvDescription(4, [0.0, -1.0, 0.0], [4.0, 1.0, 10.0], 1.0, 2.0, True, True, "base")
#: Largest float32: a message's float fields hold no larger finite value.
F32_MAX = float(np.finfo(np.float32).max)
INT32 = st.integers(-(2**31), 2**31 - 1)
INT64 = st.integers(-(2**63), 2**63 - 1)
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
#: Any float32: +-3.4e38, subnormals, NaN, both infinities (st.floats(width=32) without
#: bounds rejects a third of these long examples).
FLOAT32 = st.floats(-F32_MAX, F32_MAX, width=32) | NON_FINITE
TITLE = st.sampled_from(["", "env", "Fuel World (stochastic)", "\u2603 \U0001f916", "a\nb",
                         "nul\x00in it", "x" * 3000])


def delivered(msg: Any) -> Any:
    """Return ``msg`` as a subscription receives it: serialized and deserialized."""
    return deserialize_message(serialize_message(msg), type(msg))


def f32(values: Any) -> list[float]:
    """Return ``values`` as float32 numbers (clipped to the finite float32 range)."""
    return [float(v) for v in np.clip(np.asarray(values, dtype=np.float64), -F32_MAX, F32_MAX)
            .astype(np.float32)]


@contextmanager
def ros(**params: object) -> Iterator[None]:
    """Start rclpy with ``params`` on the command line: every node built meanwhile gets them."""
    args = ["--ros-args"]
    for key, value in params.items():
        args += ["-p", f"{key}:={value}"]
    rclpy.init(args=args)
    try:
        yield
    finally:
        rclpy.try_shutdown()


class Log:
    """Stands in for a node's logger: keeps each line as (level, text)."""

    #: The lines that reject an input (a message or a parameter request), one each.
    REJECTION = re.compile(r"(ignored|refused|rejected) ")

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def __getattr__(self, level: str) -> Callable[..., None]:
        return lambda text, **_: self.lines.append((level, str(text)))

    def rejections(self, since: int) -> list[str]:
        """Return the rejection lines logged after the first ``since`` lines."""
        return [text for _, text in self.lines[since:] if self.REJECTION.match(text)]

    def count(self, pattern: str, since: int = 0) -> int:
        """Return how many lines after the first ``since`` match ``pattern``."""
        return sum(bool(re.search(pattern, text)) for _, text in self.lines[since:])


@dataclass
class Tally:
    """What a test generated: messages (drawn, or made from a drawn seed; a flood's copies
    count once), deliveries (with the copies) and parameter requests."""

    messages: int = 0
    deliveries: int = 0
    requests: int = 0

    def count(self, copies: int = 1) -> None:
        """Count a generated message delivered ``copies`` times."""
        self.messages += 1
        self.deliveries += copies


def fuzz(examples: int) -> settings:
    """Return the settings of a fuzz run of ``examples`` examples."""
    return settings(FUZZ, max_examples=examples)


def above(limit: float) -> float:
    """Return the smallest float32 above ``limit`` (inf when none is finite)."""
    with np.errstate(over="ignore"):
        value = np.float32(limit)
        if value <= limit:
            value = np.nextafter(value, np.float32(np.inf))
    return float(value)


# -- the agent node ---------------------------------------------------------------------


@pytest.fixture
def stops(monkeypatch: pytest.MonkeyPatch) -> list[object]:
    """Record the agent node's requests to end its run, instead of shutting rclpy down."""
    asked: list[object] = []
    monkeypatch.setattr(agent_node, "rclpy",
                        SimpleNamespace(try_shutdown=lambda context: asked.append(context)))
    return asked


@pytest.fixture
def no_warm_up(monkeypatch: pytest.MonkeyPatch) -> None:
    """Build agent nodes without their warm-up: seconds each of the agent acting on a
    stand-in domain (tests/test_car_demo.py checks it)."""
    monkeypatch.setattr(agent_node, "warm_up_agent", lambda *args: 0.0)


class Agent:
    """An AgentNode whose log lines and answers (actions, RLExperimentInfo) are recorded.

    It keeps a model of the stray-description rule of docs/protocol.md: the different
    description refused last, the last valid state that did not fit the served env, and
    whether that env went silent since its last answered state.
    """

    def __init__(self, tally: Tally, stops: list[object]) -> None:
        self.node = AgentNode()
        self.log = Log()
        self.node.get_logger = lambda: self.log
        self.answers: list[RLAction | RLExperimentInfo] = []
        self.node._action_pub.publish = self.answers.append  # noqa: SLF001
        self.node._info_pub.publish = self.answers.append  # noqa: SLF001
        self.tally, self.stops = tally, stops
        self.candidate: EnvDescription | None = None
        self.misfit: RLStateReward | None = None
        self.silent = False
        self.queued: RLStateReward | None = None  # the last state before any description

    def close(self) -> None:
        self.node.destroy_node()

    def state(self, msg: RLStateReward, answered: bool | None, copies: int = 1) -> None:
        """Deliver a state ``copies`` times: each gets one answer (an action in range or an
        RLExperimentInfo) or one line.

        ``answered`` is what the test expects, None for either. Before the description a
        state is kept silently.
        """
        self.tally.count(copies)
        msg = delivered(msg)
        for _ in range(copies):
            if self.node.description is None:
                mark = len(self.log.lines)
                self.node._on_state(msg)  # noqa: SLF001
                assert not self.log.rejections(mark) and not self.answers
                self.queued = msg
            else:
                self._answer(msg, answered, lambda: self.node._on_state(msg))  # noqa: SLF001

    def _answer(self, msg: RLStateReward, answered: bool | None,
                deliver: Callable[[], None]) -> None:
        """Check that ``deliver`` (which hands the state ``msg`` over) answers it or rejects
        it with one line; a stop (steps or episodes reached) counts as its answer."""
        mark, count, stopped = len(self.log.lines), len(self.answers), len(self.stops)
        deliver()
        served = self.node.description
        answers, stops = self.answers[count:], self.stops[stopped:]
        rejected = self.log.rejections(mark)
        assert len(answers) + len(stops) + len(rejected) == 1, (msg, answers, rejected)
        assert all(re.match(r"ignored (a|an invalid) state message", t) for t in rejected)
        if answered is not None:
            assert bool(rejected) != answered, (msg, rejected)
        for answer in answers:
            if isinstance(answer, RLAction):
                assert 0 <= answer.action < served.num_actions, answer
        if rejected and rejected[0].startswith("ignored a state"):  # valid, not the env's
            self.misfit = msg
        elif not rejected:  # the served env's: what did not fit it is forgotten
            self.candidate, self.misfit, self.silent = None, None, False

    def seed(self, msg: RLEnvSeedExperience, learnt: bool | None, copies: int = 1) -> None:
        """Deliver a seed ``copies`` times: each is learnt (or kept, before the description)
        silently, or rejected with one line."""
        self.tally.count(copies)
        msg = delivered(msg)
        for _ in range(copies):
            mark = len(self.log.lines)
            kept = self.node.agent is None
            self.node._on_seed(msg)  # noqa: SLF001
            rejected = self.log.rejections(mark)
            assert len(rejected) <= 1, rejected
            assert all(t.startswith(("ignored a seed", "ignored an invalid seed"))
                       for t in rejected)
            if learnt is not None and not kept:
                assert bool(rejected) != learnt, (msg, rejected)
            if not rejected and not kept:
                key = agent_node._seed_key(msg_to_experience(msg))  # noqa: SLF001
                assert key in self.node._seen_seeds  # noqa: SLF001
            assert len(self.node._pending_seeds) <= SEED_QUEUE_DEPTH  # noqa: SLF001

    def description(self, msg: RLEnvDescription, valid: bool | None, copies: int = 1,
                    ) -> None:
        """Deliver a description ``copies`` times: taken if it is the first, else refused
        with one line; the served one again (an env's re-send) and the one refused last
        are not logged."""
        self.tally.count(copies)
        msg = delivered(msg)
        try:
            parsed = msg_to_description(msg)
        except ValueError:
            parsed = None
        assert valid is None or valid == (parsed is not None), msg
        for _ in range(copies):
            self._describe(msg, parsed)

    def _describe(self, msg: RLEnvDescription, parsed: EnvDescription | None) -> None:
        served, agent = self.node.description, self.node.agent
        mark, count = len(self.log.lines), len(self.answers)
        if served is None and parsed is not None:  # taken; the state kept meanwhile comes
            queued, self.queued = self.queued, None
            if queued is None:
                self.node._on_description(msg)  # noqa: SLF001
                assert len(self.answers) == count
            else:
                self._answer(queued, None, lambda: self.node._on_description(msg))  # noqa: SLF001
            assert same_description(self.node.description, parsed)
            assert self.log.count("environment .* ready", mark) == 1
            assert self.log.count("^dropped ", mark) <= 1
            return
        self.node._on_description(msg)  # noqa: SLF001
        rejected = self.log.rejections(mark)
        assert self.node.description is served and self.node.agent is agent
        assert len(self.answers) == count and len(self.log.lines) == mark + len(rejected)
        if parsed is None:
            assert len(rejected) == 1 and rejected[0].startswith("ignored an invalid env")
        elif same_description(parsed, served) or (
            self.candidate is not None and same_description(parsed, self.candidate)
        ):
            assert not rejected
        else:
            assert len(rejected) == 1 and rejected[0].startswith("refused a different")
            self.candidate = parsed

    def pause(self) -> None:
        """The served env sends nothing for longer than env_timeout."""
        self.node._last_state_at -= self.node.env_timeout + 1.0  # noqa: SLF001
        self.silent = True

    def tick(self) -> None:
        """Run the node's timer: it switches to the candidate exactly when the rule says."""
        served, candidate, state = self.node.description, self.candidate, self.misfit
        due = candidate is not None and state is not None and self.silent and not misfit(
            candidate, np.asarray(state.state, dtype=np.float64), state.reward,
            self.node.tolerance,
        )
        mark, count = len(self.log.lines), len(self.answers)
        self.node._on_timer()  # noqa: SLF001
        if not due:
            assert self.node.description is served and len(self.answers) == count
            assert self.log.count("switch", mark) == 0
            return
        self.candidate = self.misfit = None
        if self.node.store is not None:  # save_path holds the served env's run
            assert self.node.description is served and len(self.answers) == count
            assert self.log.count(r"^cannot switch from .* still serving", mark) == 1
            return
        assert same_description(self.node.description, candidate)
        assert self.log.count(r"^switched from .* \(no state for \d", mark) == 1
        assert len(self.answers) == count + 1  # the state of the new env, answered
        self.silent = False

    def probe(self) -> None:
        """A state of the served env is answered within PROBE_DEADLINE."""
        d = self.node.description
        msg = delivered(RLStateReward(state=f32(d.min_state), reward=float(d.max_reward)))
        start = time.monotonic()
        self._answer(msg, True, lambda: self.node._on_state(msg))  # noqa: SLF001
        assert time.monotonic() - start < PROBE_DEADLINE


def fractions(seed: int, n: int) -> np.ndarray:
    """Return ``n`` fractions from ``seed``: uniform in [0, 1], a fifth of them 0 or 1."""
    rng = np.random.default_rng(seed)
    f = rng.random(n)
    bounds = rng.random(n) < 0.2
    f[bounds] = rng.integers(0, 2, int(bounds.sum()))
    return f


def place(d: EnvDescription, seed: int) -> list[float]:
    """Return a state within ``d``'s ranges (float32 values), from ``seed``."""
    f = fractions(seed, d.num_states)
    return f32(np.clip(d.min_state + f * (d.max_state - d.min_state), d.min_state, d.max_state))


def place_reward(d: EnvDescription, seed: int) -> float:
    """Return a reward within ``d``'s range (a float32 value), from ``seed``."""
    return f32([d.min_reward + fractions(seed + 1, 1)[0] * d.reward_range])[0]


def feature(d: EnvDescription, seed: int) -> int:
    """Return a feature of ``d``, from ``seed``."""
    return seed % d.num_states


def outside(lo: float, hi: float, tolerance: float, up: bool) -> float:
    """Return a float32 beyond [lo, hi] by more than ``tolerance`` times its width (a width
    under 1 counts as 1): what the agent node rejects."""
    slack = tolerance * max(hi - lo, 1.0)
    return above(hi + slack) if up else -above(slack - lo)


def other_length(values: list[float], n: int) -> list[float]:
    """Return ``values``, one longer if it has ``n``."""
    return values if len(values) != n else [*values, 0.0]


def spoil(values: list[float], i: int, value: float) -> list[float]:
    """Return ``values`` with the ``i``-th set to ``value``."""
    return [*values[:i], value, *values[i + 1:]]


# What the agent gets is generated as specs that do not depend on the served env (one draw
# per example, not one per message: Hypothesis's draws cost most of the time), and made
# into messages for the env served when each comes. The values within the ranges come
# from a drawn seed (a draw per value costs 25-50 us), the special ones are drawn; a spec
# with a seed (at [1]) makes a run of messages of its kind, from seed, seed + 1, ...

SEED_INT = st.integers(0, 2**32 - 1)
FLOATS = st.lists(FLOAT32, max_size=10)
FLAG = st.booleans()
#: A state: one that fits (listed 4 times: likelier), or each kind of bad one, or any.
STATE = st.one_of(
    *[st.tuples(st.just("fits"), SEED_INT, FLAG, FLAG)] * 4,
    st.tuples(st.just("truncated, not terminal"), SEED_INT),
    st.tuples(st.just("non-finite"), SEED_INT, NON_FINITE),
    st.tuples(st.just("non-finite reward"), SEED_INT, NON_FINITE),
    st.tuples(st.just("outside"), SEED_INT, FLAG),
    st.tuples(st.just("reward outside"), SEED_INT, FLAG),
    st.tuples(st.just("length"), SEED_INT, FLOATS),
    st.tuples(st.just("long"), SEED_INT, st.sampled_from([1000, 100_000])),
    st.tuples(st.just("anything"), FLOATS, FLOAT32, FLAG, FLAG),
)
#: A seed experience: one that fits (3 times), or each kind of bad one, or any.
SEED = st.one_of(
    *[st.tuples(st.just("fits"), SEED_INT, FLAG)] * 3,
    st.tuples(st.just("action"), SEED_INT, st.sampled_from(["-1", "n", "min", "max"])),
    st.tuples(st.just("length"), FLOATS),
    st.tuples(st.just("lengths differ"), SEED_INT, FLOATS),
    st.tuples(st.just("non-finite"), SEED_INT, NON_FINITE),
    st.tuples(st.just("non-finite reward"), SEED_INT, NON_FINITE),
    st.tuples(st.just("outside"), SEED_INT, FLAG),
    st.tuples(st.just("anything"), FLOATS, INT32, FLOATS, FLOAT32, FLAG),
)


def state_message(spec: tuple, d: EnvDescription, tolerance: float,
                  ) -> tuple[RLStateReward, bool | None]:
    """Return the state of ``spec`` for an agent serving ``d``, and whether it is answered
    (None: either)."""
    match spec:
        case ("fits", seed, terminal, truncated):
            return RLStateReward(state=place(d, seed), reward=place_reward(d, seed),
                                 terminal=terminal or truncated, truncated=truncated), True
        case ("anything", state, reward, terminal, truncated):
            return RLStateReward(state=state, reward=reward, terminal=terminal,
                                 truncated=truncated), None
        case ("truncated, not terminal", seed):
            return RLStateReward(state=place(d, seed), reward=place_reward(d, seed),
                                 truncated=True), False
        case ("non-finite", seed, value):
            state = spoil(place(d, seed), feature(d, seed), value)
            reward = place_reward(d, seed)
        case ("non-finite reward", seed, reward):
            state = place(d, seed)
        case ("outside", seed, up):
            i = feature(d, seed)
            state = spoil(place(d, seed), i,
                          outside(d.min_state[i], d.max_state[i], tolerance, up))
            reward = place_reward(d, seed)
        case ("reward outside", seed, up):
            state = place(d, seed)
            reward = outside(d.min_reward, d.max_reward, tolerance, up)
        case ("length", seed, values):
            state, reward = other_length(values, d.num_states), place_reward(d, seed)
        case ("long", seed, length):
            state, reward = [0.0] * length, place_reward(d, seed)
    return RLStateReward(state=state, reward=reward), False


def seed_message(spec: tuple, d: EnvDescription, tolerance: float,
                 ) -> tuple[RLEnvSeedExperience, bool | None]:
    """Return the seed of ``spec`` for an agent serving ``d``, and whether it is learnt
    (None: either)."""
    n, reward = d.num_states, d.max_reward
    match spec:
        case ("fits", seed, terminal):
            return RLEnvSeedExperience(
                from_state=place(d, seed), action=seed % d.num_actions,
                to_state=place(d, seed + 2), reward=place_reward(d, seed), terminal=terminal,
            ), True
        case ("anything", before, action, after, reward, terminal):
            return RLEnvSeedExperience(from_state=before, action=action, to_state=after,
                                       reward=reward, terminal=terminal), None
        case ("action", seed, which):
            action = {"-1": -1, "n": d.num_actions, "min": -(2**31), "max": 2**31 - 1}[which]
            return RLEnvSeedExperience(from_state=place(d, seed), action=action,
                                       to_state=place(d, seed), reward=reward), False
        case ("length", values):
            before = after = other_length(values, n)
        case ("lengths differ", seed, values):
            before, after = place(d, seed), other_length(values, n)
        case ("non-finite", seed, value):
            before, after = place(d, seed), spoil(place(d, seed), feature(d, seed), value)
        case ("non-finite reward", seed, reward):
            before = after = place(d, seed)
        case ("outside", seed, up):
            i = feature(d, seed)
            before = after = spoil(place(d, seed), i,
                                   outside(d.min_state[i], d.max_state[i], tolerance, up))
    return RLEnvSeedExperience(from_state=before, action=0, to_state=after,
                               reward=reward), False


#: Finite float32 values for ranges: the extremes likely.
BOUND = st.sampled_from([0.0, -0.0, 1.0, -1.0, 4.0, 1e-45, 1e-38, 1e30, -1e30, F32_MAX,
                         -F32_MAX]) | st.floats(-F32_MAX, F32_MAX, width=32)


@st.composite
def valid_descriptions(draw: st.DrawFn, max_actions: int = MAX_ACTIONS,
                       max_features: int = 64) -> EnvDescription:
    """Draw any valid description: 1 to ``max_actions`` actions, 1 to ``max_features``
    features, finite float32 ranges within two drawn bounds (some of no width)."""
    actions = draw(st.sampled_from([1, 2, 5, max_actions]) | st.integers(1, max_actions))
    n = draw(st.integers(1, max_features))
    lo, hi = sorted([draw(BOUND), draw(BOUND)])
    f = np.sort(fractions(draw(SEED_INT), 2 * n).reshape(n, 2), axis=1)
    bounds = np.asarray(f32(np.clip(lo + f.ravel() * (hi - lo), lo, hi))).reshape(n, 2)
    return EnvDescription(actions, bounds[:, 0], bounds[:, 1], draw(BOUND),
                          abs(draw(BOUND)), draw(FLAG), draw(FLAG), draw(TITLE))


VALID_DESCRIPTIONS = valid_descriptions()
#: The envs that appear while one is served (switches build agents for them).
OTHER_DESCRIPTIONS = valid_descriptions(max_features=8)


@st.composite
def invalid_descriptions(draw: st.DrawFn) -> RLEnvDescription:
    """Draw a description that no node may take: each kind of fault, one at a time."""
    d = draw(valid_descriptions(max_actions=16, max_features=4))
    msg = description_to_msg(d)
    fault = draw(st.sampled_from(["actions", "num_states", "no features", "lengths differ",
                                  "min above max", "non-finite range", "non-finite reward",
                                  "reward range"]))
    if fault == "actions":
        msg.num_actions = draw(st.sampled_from([0, -1, MAX_ACTIONS + 1, 10**9, -(2**31),
                                                2**31 - 1]))
    elif fault == "num_states":
        msg.num_states += 1
    elif fault == "no features":
        msg.num_states, msg.min_state_range, msg.max_state_range = 0, [], []
    elif fault == "lengths differ":
        msg.max_state_range = [*f32(d.max_state), 1.0]
    elif fault == "min above max":
        msg.min_state_range = [above(v) for v in d.max_state]
    elif fault == "non-finite range":
        msg.min_state_range = [draw(NON_FINITE)] * d.num_states
    elif fault == "non-finite reward":
        msg.max_reward = draw(NON_FINITE)
    else:
        msg.reward_range = draw(NON_FINITE | st.floats(max_value=float(np.float32(-1e-6)),
                                                       width=32))
    return msg


INVALID_DESCRIPTIONS = invalid_descriptions()
#: A description: the served one again, another valid one, an invalid one, or any.
DESCRIPTION = st.one_of(
    st.just(("served",)),
    st.tuples(st.just("valid"), VALID_DESCRIPTIONS.map(description_to_msg)),
    st.tuples(st.just("invalid"), INVALID_DESCRIPTIONS),
    st.tuples(st.just("anything"), st.builds(
        RLEnvDescription, num_actions=INT32, num_states=st.integers(-1, 4) | INT32,
        min_state_range=st.lists(FLOAT32, max_size=4),
        max_state_range=st.lists(FLOAT32, max_size=4), max_reward=FLOAT32,
        reward_range=FLOAT32, episodic=FLAG, stochastic=FLAG, title=TITLE,
    )),
)
#: Copies of a message in a flood.
FLOOD = st.sampled_from([2, 3, 5, 10, 20, 50])
#: Messages in a run of one spec (each from the next seed).
RUN = st.sampled_from([1, 2, 3, 5, 8])


def agent_events(others: st.SearchStrategy[EnvDescription]) -> st.SearchStrategy[tuple]:
    """Return the strategy of what happens to an agent (see drive_agent), ``others`` the
    envs that appear."""
    return st.one_of(
        *[st.tuples(st.just("state"), STATE, RUN)] * 8,
        *[st.tuples(st.just("seed"), SEED, RUN)] * 4,
        st.tuples(st.just("description"), DESCRIPTION, st.just(1)),
        st.tuples(st.just("flood"), st.tuples(st.just("state"), STATE, st.just(1))
                  | st.tuples(st.just("seed"), SEED, st.just(1))
                  | st.tuples(st.just("description"), DESCRIPTION, st.just(1)), FLOOD),
        st.just(("pause",)),
        st.tuples(st.sampled_from(["successor", "stray"]), st.tuples(
            others, st.lists(SEED, max_size=3), STATE, FLAG)),
    )


#: What may come before the first description: states, seeds, invalid descriptions.
EARLY = st.lists(st.tuples(st.just("state"), STATE, RUN) | st.tuples(st.just("seed"), SEED, RUN)
                 | st.tuples(st.just("invalid"), INVALID_DESCRIPTIONS, st.just(1)), max_size=6)


def deliver(agent: Agent, event: tuple, copies: int = 1) -> None:
    """Deliver the ``(kind, spec, run)`` messages to ``agent``, each ``copies`` times."""
    kind, spec, run = event
    seeded = len(spec) > 1 and type(spec[1]) is int  # not a flag
    for offset in range(run if seeded else 1):
        deliver_one(agent, kind, (spec[0], spec[1] + offset, *spec[2:]) if offset else spec,
                    copies)


def deliver_one(agent: Agent, kind: str, spec: tuple, copies: int) -> None:
    """Deliver the message of ``spec`` to ``agent`` ``copies`` times."""
    d, tolerance = agent.node.description or BASE, agent.node.tolerance
    if kind == "state":
        agent.state(*state_message(spec, d, tolerance), copies)
    elif kind == "seed":
        agent.seed(*seed_message(spec, d, tolerance), copies)
    elif spec == ("served",):
        agent.description(description_to_msg(d), True, copies)
    else:
        agent.description(spec[1], {"valid": True, "invalid": False}.get(spec[0]), copies)


def start_agent(agent: Agent, early: list[tuple], first: EnvDescription) -> None:
    """Deliver what comes before the description (kept, or one line), then ``first``."""
    for event in early:
        if event[0] == "invalid":
            agent.description(event[1], False)
        else:  # kept until the description: no expectation yet
            deliver(agent, event)
    agent.description(description_to_msg(first), True)
    agent.probe()


def drive_agent(agent: Agent, events: list[tuple]) -> None:
    """Deliver ``events`` to ``agent``, each followed by the probe.

    An event is one message, a flood of one message, a pause of the served env and the
    node's timer, or another env that appears (its description, seeds and a state, then a
    pause and the timer: a switch if the state fits it, by the rule), or a stray one (the
    same, but the served env sends a state before the pause: no switch).
    """
    for event in events:
        d, tolerance = agent.node.description, agent.node.tolerance
        match event:
            case ("state" | "seed" | "description", _, _):
                deliver(agent, event)
            case ("flood", message, copies):
                deliver(agent, message, copies)
            case ("pause",):
                agent.pause()
                agent.tick()
            case (kind, (other, seeds, state, state_first)):
                if state_first:  # ROS 2 does not order messages across topics
                    agent.state(state_message(state, other, tolerance)[0], None)
                agent.description(description_to_msg(other), True)
                for spec in seeds:
                    agent.seed(seed_message(spec, other, tolerance)[0], None)
                if not state_first:
                    agent.state(state_message(state, other, tolerance)[0], None)
                if kind == "stray":
                    agent.state(RLStateReward(state=f32(d.min_state),
                                              reward=float(d.max_reward)), True)
                agent.pause()
                agent.tick()
        agent.probe()


#: Small envs, for an agent that builds trees and planners per env.
SMALL_DESCRIPTIONS = valid_descriptions(max_actions=16, max_features=4)
#: The agents fuzzed: options, examples, events per example, envs (the first, those that
#: appear), the messages wanted. The Q-learner covers the node's logic cheaply (10,000
#: messages); TEXPLORE's model and planning threads (answering at once, immediate) and its
#: memory cap see the same; with save_path each example has a directory of its own, which
#: holds the first env's run (a switch is refused).
AGENT_CASES = {
    "qlearner": ({"agent": "qlearner"}, 55, 100, VALID_DESCRIPTIONS, OTHER_DESCRIPTIONS,
                 10_000),
    "texplore": ({"agent": "texplore", "nmodels": 2, "immediate": "true",
                  "max_experiences": 40}, 12, 40, SMALL_DESCRIPTIONS, SMALL_DESCRIPTIONS, 500),
    "save_path": ({"agent": "qlearner", "save_path": "{tmp}/save", "save_period": 0.0}, 8, 40,
                  SMALL_DESCRIPTIONS, SMALL_DESCRIPTIONS, 300),
}


@pytest.mark.parametrize("case", AGENT_CASES)
def test_fuzz_the_agent_node_with_messages(case: str, no_warm_up: None,
                                           stops: list[object], tmp_path: Path) -> None:
    options, examples, events, first, others, goal = AGENT_CASES[case]
    options = {k: str(v).format(tmp=tmp_path) for k, v in options.items()}
    tally = Tally()
    with ros(seed=3, env_timeout=ENV_TIMEOUT, **options):

        @fuzz(examples)
        @given(EARLY, st.just(BASE) | first,
               st.lists(agent_events(others), min_size=events, max_size=events))
        def run(early: list[tuple], first: EnvDescription, events: list[tuple]) -> None:
            shutil.rmtree(tmp_path / "save", ignore_errors=True)
            agent = Agent(tally, stops)
            try:
                start_agent(agent, early, first)
                drive_agent(agent, events)
            finally:
                agent.close()

        run()
    assert not stops
    assert tally.messages >= goal, tally


# -- the env node -----------------------------------------------------------------------


class Env:
    """An EnvNode whose log lines and published states, descriptions and seeds are recorded.

    It starts with an RLExperimentInfo, as a run does: the start state is the first
    recorded.
    """

    def __init__(self, tally: Tally) -> None:
        self.node = EnvNode()
        self.log = Log()
        self.node.get_logger = lambda: self.log
        self.states: list[RLStateReward] = []
        self.announced: list[RLEnvDescription | RLEnvSeedExperience] = []
        self.node._state_pub.publish = self.states.append  # noqa: SLF001
        self.node._description_pub.publish = self.announced.append  # noqa: SLF001
        self.node._seed_pub.publish = self.announced.append  # noqa: SLF001
        self.tally = tally
        self.actions = self.node.env.num_actions
        self.steps = 0  # actions answered in this episode
        self.info(RLExperimentInfo())

    def close(self) -> None:
        self.node.destroy_node()

    def action(self, msg: RLAction, copies: int = 1) -> None:
        """Deliver an action ``copies`` times: each is answered with one state if it is in
        range and the episode goes on, else rejected with one line."""
        self.tally.count(copies)
        msg = delivered(msg)
        for _ in range(copies):
            self._act(msg)

    def _act(self, msg: RLAction) -> None:
        ended = self.states[-1].terminal
        mark, count = len(self.log.lines), len(self.states)
        self.node._on_action(msg)  # noqa: SLF001
        states, rejected = self.states[count:], self.log.rejections(mark)
        assert len(states) + len(rejected) == 1, (msg, states, rejected)
        assert bool(states) == (0 <= msg.action < self.actions and not ended), rejected
        assert all(t.startswith(f"rejected action {msg.action}: ") for t in rejected)
        if states:
            self.steps += 1
            self._check(states[0])
            cap = self.node.max_steps
            assert states[0].terminal or not cap or self.steps < cap  # the cap ends it

    def info(self, msg: RLExperimentInfo) -> None:
        """Deliver an RLExperimentInfo: always answered with a start state (reward 0)."""
        mark, count = len(self.log.lines), len(self.states)
        self.node._on_experiment_info(delivered(msg))  # noqa: SLF001
        states = self.states[count:]
        assert len(states) == 1 and states[0].reward == 0.0 and not self.log.rejections(mark)
        assert self.log.count(rf"^episode {msg.episode_number} ended", mark) == 1
        self._check(states[0])
        self.steps = 0

    def _check(self, state: RLStateReward) -> None:
        d = self.node.env.description
        assert len(state.state) == d.num_states and np.all(np.isfinite(state.state))
        assert math.isfinite(state.reward) and (state.terminal or not state.truncated)

    def subscribers(self, topics: list[str]) -> None:
        """New subscribers of ``topics`` appear: each topic's last messages are re-sent."""
        for topic in topics:
            self.node._matched[topic] += 1  # noqa: SLF001 (what the matched event does)
        count, announced = len(self.states), len(self.announced)
        self.node._on_resend()  # noqa: SLF001
        states, resent = self.states[count:], self.announced[announced:]
        assert len(states) == (STATE_REWARD_TOPIC in topics)
        assert all(delivered(s) == delivered(self.states[count - 1]) for s in states)
        announce = DESCRIPTION_TOPIC in topics or SEED_TOPIC in topics
        assert len(resent) == announce * (1 + len(self.node.seeds))

    def probe(self) -> None:
        """A valid action is answered (after an RLExperimentInfo if the episode ended)."""
        if self.states[-1].terminal:
            self.info(RLExperimentInfo())
        start = time.monotonic()
        self._act(delivered(RLAction(action=self.actions - 1)))
        assert time.monotonic() - start < PROBE_DEADLINE


#: What happens to an env (see drive_env), with weights.
ENV_EVENTS = st.one_of(
    *[st.tuples(st.just("actions"), st.lists(st.integers(-1, 8) | INT32, min_size=1,
                                             max_size=10))] * 8,
    st.tuples(st.just("info"), st.builds(RLExperimentInfo, episode_number=INT32,
                                         episode_reward=FLOAT32, number_actions=INT32)),
    st.tuples(st.just("flood"), st.integers(-1, 8) | INT32,
              st.sampled_from([2, 5, 20])),
    st.tuples(st.just("subscribers"), st.lists(
        st.sampled_from([DESCRIPTION_TOPIC, SEED_TOPIC, STATE_REWARD_TOPIC]), unique=True)),
)


def drive_env(env: Env, events: list[tuple]) -> None:
    """Deliver ``events`` to ``env``, each followed by the probe: actions, an
    RLExperimentInfo, a flood of one action, or new subscribers."""
    for event in events:
        match event:
            case ("actions", actions):
                for action in actions:
                    env.action(RLAction(action=action))
            case ("info", msg):
                env.tally.count()
                env.info(msg)
            case ("flood", action, copies):
                env.action(RLAction(action=action), copies)
            case ("subscribers", topics):
                env.subscribers(topics)
        env.probe()


@pytest.mark.parametrize(("domain", "examples", "goal"),
                         [("taxi", 65, 10_000), ("fuelworld", 12, 1_500)])
def test_fuzz_the_env_node_with_messages(domain: str, examples: int, goal: int) -> None:
    tally = Tally()
    with ros(env=domain, seed=5):
        env = Env(tally)  # one long run: each example is an episode or more of it

        @fuzz(examples)
        @given(st.lists(ENV_EVENTS, min_size=100, max_size=100))
        def run(events: list[tuple]) -> None:
            env.info(RLExperimentInfo())
            drive_env(env, events)

        try:
            run()
        finally:
            env.close()
    assert tally.messages >= goal, tally


# -- parameters -------------------------------------------------------------------------

T = ParameterType
#: Any ParameterValue that ``ros2 param set`` (or any client) can send, of every type.
PARAMETER_VALUES = st.one_of(
    st.just(ParameterValue(type=T.PARAMETER_NOT_SET)),
    st.builds(ParameterValue, type=st.just(T.PARAMETER_BOOL), bool_value=FLAG),
    *[st.builds(ParameterValue, type=st.just(T.PARAMETER_INTEGER),
                integer_value=st.integers(-3, 10) | INT64)] * 3,
    *[st.builds(ParameterValue, type=st.just(T.PARAMETER_DOUBLE), double_value=st.floats()
                | st.sampled_from([0.0, -0.0, 1e-12, 0.001, 0.00099, 0.5, 86400.0, 86400.5,
                                   1e10, 1e308, 5e-324, -1.0]))] * 3,
    st.builds(ParameterValue, type=st.just(T.PARAMETER_STRING), string_value=st.sampled_from(
        ["", ".inf", ".nan", "1e10", "-1", "true", "qlearner", "taxi"]) | st.text(max_size=8)),
    st.builds(ParameterValue, type=st.just(T.PARAMETER_BYTE_ARRAY),
              byte_array_value=st.lists(st.binary(min_size=1, max_size=1), max_size=3)),
    st.builds(ParameterValue, type=st.just(T.PARAMETER_BOOL_ARRAY),
              bool_array_value=st.lists(FLAG, max_size=3)),
    st.builds(ParameterValue, type=st.just(T.PARAMETER_INTEGER_ARRAY),
              integer_array_value=st.lists(INT64, max_size=3)),
    st.builds(ParameterValue, type=st.just(T.PARAMETER_DOUBLE_ARRAY),
              double_array_value=st.lists(st.floats(), max_size=3)),
    st.builds(ParameterValue, type=st.just(T.PARAMETER_STRING_ARRAY),
              string_array_value=st.lists(st.text(max_size=4), max_size=3)),
)

#: Values that many of the run-time parameters take.
LIKELY_VALUES = st.one_of(
    st.builds(ParameterValue, type=st.just(T.PARAMETER_INTEGER),
              integer_value=st.integers(0, 5) | st.integers(0, 10**6)),
    st.builds(ParameterValue, type=st.just(T.PARAMETER_DOUBLE),
              double_value=st.floats(0.0, 100.0) | st.floats(0.0, 1e300)),
)


def at_least(low: float) -> Callable[[Any], bool]:
    """Return the check of an integer parameter that must be >= ``low``."""
    return lambda value: type(value) is int and value >= low


def finite_at_least_0(value: Any) -> bool:
    return type(value) in (int, float) and math.isfinite(value) and value >= 0


def resend_period(value: Any) -> bool:
    low, high = RESEND_BOUNDS
    return type(value) in (int, float) and (value == 0 or low <= value <= high)


#: The parameters each node takes at run time, and the values it takes (docs/protocol.md);
#: it refuses every other change.
RUNTIME = {
    "agent": {"episodes": at_least(0), "steps": at_least(0), "max_steps": at_least(0),
              "range_tolerance": finite_at_least_0, "env_timeout": finite_at_least_0,
              "save_period": finite_at_least_0},
    "env": {"max_steps": at_least(-1), "resend_period": resend_period},
}
#: The agent node's attribute of each run-time parameter.
AGENT_ATTRIBUTES = {"episodes": "max_episodes", "steps": "max_steps",
                    "max_steps": "episode_cap", "range_tolerance": "tolerance",
                    "env_timeout": "env_timeout", "save_period": "save_period"}


def requests(node: Any, kind: str) -> st.SearchStrategy[tuple[bool, list[ParameterMsg]]]:
    """Return a strategy of (atomic?, parameters) for ``node``: each name is one of the
    node's (its run-time ones likelier) or none of its, each value any."""
    names = sorted(node._parameters)  # noqa: SLF001 (rclpy has no public accessor)
    name = st.sampled_from(sorted(RUNTIME[kind])) | st.sampled_from([*names, "no_such"])
    parameter = st.builds(ParameterMsg, name=name, value=PARAMETER_VALUES | LIKELY_VALUES)
    return st.tuples(FLAG, st.lists(parameter, max_size=3))


def send(node: Any, kind: str, log: Log, atomic: bool, params: list[ParameterMsg],
         tally: Tally) -> None:
    """Send ``params`` to ``node`` as ``ros2 param set`` does (through its parameter
    service, one request, or one per parameter), and check what it answered and did."""
    tally.requests += 1
    rules = RUNTIME[kind]
    params = [delivered(p) for p in params]
    before = {name: p.value for name, p in node._parameters.items()}  # noqa: SLF001
    mark = len(log.lines)
    service = node._parameter_service  # noqa: SLF001
    if atomic:
        response = service._set_parameters_atomically_callback(  # noqa: SLF001
            SetParametersAtomically.Request(parameters=params),
            SetParametersAtomically.Response())
        results, groups = [response.result], [params]
    else:
        response = service._set_parameters_callback(  # noqa: SLF001
            SetParameters.Request(parameters=params), SetParameters.Response())
        results, groups = response.results, [[p] for p in params]
    assert len(results) == len(groups)
    taken: dict[str, Any] = {}
    for result, group in zip(results, groups, strict=True):
        values = [Parameter.from_parameter_msg(p) for p in group]
        ok = bool(group) and all(p.name in rules and rules[p.name](p.value) for p in values)
        assert result.successful == ok, (group, result.reason)
        if ok:
            taken.update((p.name, p.value) for p in values)
    lines = log.lines[mark:]
    refused = sum(not r.successful for r in results)
    assert len(log.rejections(mark)) == refused, (params, results, lines)
    assert sum(text.startswith("parameter ") for _, text in lines) == sum(
        len(g) for r, g in zip(results, groups, strict=True) if r.successful)
    after = {name: p.value for name, p in node._parameters.items()}  # noqa: SLF001
    assert after == {**before, **taken}  # taken whole, or refused whole


def runtime_state(node: Any, kind: str) -> None:
    """Check that what the node uses is what its parameters say."""
    value = {name: node.get_parameter(name).value for name in RUNTIME[kind]}
    if kind == "agent":
        for name, attr in AGENT_ATTRIBUTES.items():
            assert getattr(node, attr) == value[name], name
        return
    cap = value["max_steps"]
    assert node.max_steps == (node._default_cap if cap == -1 else cap)  # noqa: SLF001
    period, timer = value["resend_period"], node._resend_timer  # noqa: SLF001
    assert node.resend_period == period and timer.is_canceled() == (period == 0)
    assert not period or timer.timer_period_ns == int(period * 1e9)


def fuzz_parameters(node: Any, kind: str, log: Log, probe: Callable[[], None]) -> Tally:
    """Send 5 generated requests per example to ``node``, each followed by ``probe``;
    each example starts from the run-time parameters' defaults."""
    tally = Tally()
    defaults = [node.get_parameter(name) for name in RUNTIME[kind]]

    @fuzz(110)
    @given(st.lists(requests(node, kind), min_size=5, max_size=5))
    def run(batch: list[tuple[bool, list[ParameterMsg]]]) -> None:
        assert all(result.successful for result in node.set_parameters(defaults))
        for atomic, params in batch:
            send(node, kind, log, atomic, params, tally)
            runtime_state(node, kind)
            probe()

    run()
    return tally


def test_fuzz_the_agent_node_with_parameters(no_warm_up: None,
                                             stops: list[object]) -> None:
    with ros(agent="qlearner", seed=3, env_timeout=ENV_TIMEOUT):
        agent = Agent(Tally(), stops)
        try:
            agent.description(description_to_msg(BASE), True)
            tally = fuzz_parameters(agent.node, "agent", agent.log, agent.probe)
        finally:
            agent.close()
    assert tally.requests >= 500, tally


def test_fuzz_the_env_node_with_parameters() -> None:
    with ros(env="taxi", seed=5):
        env = Env(Tally())
        try:
            tally = fuzz_parameters(env.node, "env", env.log, env.probe)
        finally:
            env.close()
    assert tally.requests >= 500, tally


# -- what the fuzzing found, and floods as the issue's -----------------------------------


def test_a_max_steps_lowered_below_the_episode_cuts_it_at_the_next_state() -> None:
    # found by the fuzz: the env refused the answer to the state it had sent untruncated,
    # as after a cut, and the agent waited for a state for ever (a wedged pair)
    with ros(env="taxi", seed=5, stochastic="false"):
        env = Env(Tally())
        try:
            env.action(RLAction(action=0), copies=3)
            max_steps = ParameterValue(type=T.PARAMETER_INTEGER, integer_value=2)
            send(env.node, "env", env.log, True, [ParameterMsg(name="max_steps",
                                                               value=max_steps)], Tally())
            env.action(RLAction(action=0))  # answered: the state after it is cut
            assert env.states[-1].terminal and env.states[-1].truncated
            env.action(RLAction(action=0))  # refused, until the reset
            env.probe()
        finally:
            env.close()


def test_a_change_that_rclpy_refuses_itself_is_logged_too() -> None:
    # found by the fuzz: a read-only parameter, an undeclared one or another type for
    # use_sim_time were refused by rclpy before the node's callback, with no log line
    with ros(env="taxi", seed=5):
        env = Env(Tally())
        try:
            for name, value in [("env", ParameterValue(type=T.PARAMETER_STRING,
                                                       string_value="fuelworld")),
                                ("no_such", ParameterValue(type=T.PARAMETER_BOOL)),
                                ("use_sim_time", ParameterValue(type=T.PARAMETER_INTEGER))]:
                send(env.node, "env", env.log, False, [ParameterMsg(name=name, value=value)],
                     Tally())
            assert [text for _, text in env.log.lines[-3:]] == [
                "rejected a parameter change: env is read-only: restart the env node to "
                "change it",
                "rejected a parameter change: the env node has no parameter no_such",
                "rejected a parameter change: use_sim_time must be of type bool, got integer",
            ]
        finally:
            env.close()


def test_floods_of_10000_messages(no_warm_up: None, stops: list[object]) -> None:
    tally = Tally()
    with ros(**{"rl_agent:agent": "qlearner", "rl_agent:env_timeout": ENV_TIMEOUT,
                "rl_env:env": "taxi"}):
        agent = Agent(tally, stops)
        try:
            start_agent(agent, [], BASE)
            for event in [("state", ("fits", 1, False, False), 1),
                          ("state", ("long", 1, 1000), 1), ("seed", ("length", [1.0, 2.0]), 1),
                          ("seed", ("fits", 2, False), 1)]:
                deliver(agent, event, copies=10_000)
                kept = len(agent.node._pending_seeds)  # noqa: SLF001 (maybe a successor's)
                assert kept == (SEED_QUEUE_DEPTH if event[1][0] == "length" else 0)
                agent.probe()  # the served env: what did not fit it is forgotten
        finally:
            agent.close()
        env = Env(tally)
        try:
            for action in (0, 6, -1):
                env.action(RLAction(action=action), copies=10_000)
                env.probe()
        finally:
            env.close()
    assert tally.deliveries == 1 + 7 * 10_000, tally  # and the description


# -- a Ctrl-C while a node starts ---------------------------------------------------------


@pytest.mark.parametrize(("package", "name"), [("rl_agent", "agent"), ("rl_env", "env")])
def test_a_ctrl_c_while_a_node_imports_ends_it_with_one_line(package: str, name: str) -> None:
    # ros2 launch interrupts every node when one ends, also one that still imports (the
    # agent, when the env node failed at once): it printed a KeyboardInterrupt traceback
    # and exited -2. -X importtime writes a line as each import ends: the signal goes once
    # rclpy is in, while the node's own modules import (a second and more).
    proc = subprocess.Popen([sys.executable, "-X", "importtime", executable(package, name)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    watchdog = threading.Timer(60, proc.kill)  # a node that was not interrupted runs on
    watchdog.start()
    try:
        for line in proc.stderr:
            if re.search(r"\|\s+rclpy$", line.rstrip()):
                proc.send_signal(signal.SIGINT)
                break
        out, err = proc.communicate()
    finally:
        watchdog.cancel()
    lines = [line for line in err.splitlines() if not line.startswith("import time:")]
    assert (proc.returncode, lines, out) == (0, [f"{name}: interrupted while starting"], "")
