"""The real-time architecture: threads' lifecycle, errors, deadlines, model swaps, seeding."""

import gc
import os
import sys
import threading
import time

import numpy as np
import pytest

from conftest import CHAIN, chain_episode
from rl_agent.agents.model_based import ModelBasedAgent
from rl_agent.models.factored import FactoredModel
from rl_agent.planners.uct import UCT
from rl_agent.realtime import RealTimePlanner, Worker, WorkerError
from rl_common import Experience
from rl_env import make

THREADS = ("model learning", "planning")


def chain_agent(**options):
    options = {"model": "c45tree", "planner": "paralleluct", "rollouts": 50, "seed": 3,
               **options}
    return ModelBasedAgent(CHAIN, **options)


def background_threads():
    """Return the names of the live real-time threads."""
    return sorted(t.name for t in threading.enumerate() if t.name in THREADS)


def test_worker_raises_its_error_in_the_caller_and_stops():
    def loop(stop):
        raise ZeroDivisionError("boom")

    worker = Worker("test", loop)
    worker.start()
    worker.stop()
    assert not worker.alive
    with pytest.raises(WorkerError, match="boom") as info:
        worker.check()
    assert isinstance(info.value.__cause__, ZeroDivisionError)


def test_threads_start_with_the_agent_and_are_joined_by_close():
    assert background_threads() == []
    agent = chain_agent()
    workers = agent._realtime._workers  # noqa: SLF001
    assert background_threads() == sorted(THREADS)
    assert all(w.alive for w in workers)
    agent.close()
    assert not any(w.alive for w in workers)
    assert background_threads() == []


def test_no_thread_outlives_its_agent_over_100_cycles():
    before = threading.active_count()
    for _ in range(100):
        agent = chain_agent()
        agent.close()
        agent.close()  # idempotent
    assert threading.active_count() == before


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread niceness")
def test_the_planning_thread_alone_yields_its_priority_in_the_wall_clock_modes():
    process = os.getpriority(os.PRIO_PROCESS, 0)
    with chain_agent(rollouts=0, nice=5) as agent:
        learner, planner = (w._thread.native_id for w in agent._realtime._workers)  # noqa: SLF001
        deadline = time.monotonic() + 10
        while os.getpriority(os.PRIO_PROCESS, planner) == process and time.monotonic() < deadline:
            time.sleep(0.01)  # the thread sets its priority as it starts
        assert os.getpriority(os.PRIO_PROCESS, planner) == min(19, process + 5)
        assert os.getpriority(os.PRIO_PROCESS, learner) == process
        assert os.getpriority(os.PRIO_PROCESS, 0) == process
    with chain_agent(nice=5) as agent:  # rollouts=N: no deadline to protect
        assert agent._realtime.nice == 0  # noqa: SLF001
    with pytest.raises(ValueError, match="nice must be in"):
        chain_agent(nice=20)


def test_an_agent_dropped_without_close_stops_its_threads():
    agent = chain_agent(rollouts=0)  # the wall clock: the planner would run on and on
    workers = agent._realtime._workers  # noqa: SLF001
    del agent
    gc.collect()
    assert not any(w.alive for w in workers)
    assert background_threads() == []


def test_paralleluct_learns_the_chain():
    with chain_agent() as agent:
        steps = [chain_episode(agent) for _ in range(6)]
    assert steps[-1] == 4, steps  # the shortest path: right, four times


def taxi_actions(planner, seed, steps=40):
    """Return the actions of a texplore agent in ``steps`` steps of stochastic Taxi."""
    env = make("taxi", seed=0)
    agent = ModelBasedAgent(env.description, planner=planner, rollouts=30, seed=seed)
    try:
        agent.seed_with(env.seed_experiences())
        env.reset()
        actions = [agent.first_action(env.sensation())]
        for _ in range(steps):
            reward = env.apply(actions[-1])
            if env.terminal():
                agent.last_action(reward)
                env.reset()
                actions.append(agent.first_action(env.sensation()))
            else:
                actions.append(agent.next_action(reward, env.sensation()))
        return actions
    finally:
        agent.close()


def test_the_rollouts_mode_is_reproducible_and_acts_as_the_sequential_agent():
    actions = taxi_actions("paralleluct", seed=3)
    assert taxi_actions("paralleluct", seed=3) == actions
    # the same streams, the same work in the same order as the sequential agent
    assert taxi_actions("uct", seed=3) == actions
    assert taxi_actions("paralleluct", seed=4) != actions


def test_model_planner_and_acting_draw_from_separate_streams():
    agent = chain_agent()
    try:
        streams = [agent.rng, agent.model.rng, agent.planner.rng]
        assert len({id(s) for s in streams}) == 3
        firsts = [s.bit_generator.seed_seq for s in streams]
        assert len({f.spawn_key for f in firsts}) == 3
        assert {f.entropy for f in firsts} == {3}  # all children of the agent's seed
    finally:
        agent.close()


class SlowModel(FactoredModel):
    """A factored model whose updates can block, spin or raise, counting what they did.

    ``hold``: each update busy-waits (holding the GIL between the interpreter's switches)
    until ``release`` is set. ``fail``: each update raises. ``packs``: the packed model and
    copies of its arrays after each update that changed the model, by generation.
    """

    hold = False
    fail = False

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.started = threading.Event()
        self.release = threading.Event()
        self.finished = 0
        self.packs = {}

    def update(self, experiences, histories=None):
        self.started.set()
        if self.fail:
            raise RuntimeError("the learner broke")
        while self.hold and not self.release.is_set():
            pass
        changed = super().update(experiences, histories)
        if changed:
            packed = self.packed
            self.packs[self.generation] = (packed, packed.ints.copy(), packed.floats.copy())
        self.finished += 1
        return changed


class RecordingUCT(UCT):
    """A UCT that keeps every snapshot it is given (with copies of its arrays then)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.taken = []

    def plan_on_packed(self, form):
        packed = None if form is None else form[0]
        if packed is not None:
            self.taken.append((packed, packed.ints.copy(), packed.floats.copy()))
        super().plan_on_packed(form)


class StallingUCT(UCT):
    """A UCT whose second chunk of rollouts from state 1 stalls for ``STALL`` seconds (once)."""

    STALL = 3.0

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.chunks_from_1 = 0

    def search(self, state, history, rollouts):
        super().search(state, history, rollouts)
        if state[0] == 1.0:
            self.chunks_from_1 += 1
            if self.chunks_from_1 == 2:
                time.sleep(self.STALL)  # the search lock held, as a long chunk would


class HugeChunkUCT(UCT):
    """A UCT whose every chunk from state 1 asks for 10**12 rollouts (hours of search).

    ``started``: the states chunks were started from; ``done``: the rollouts run from each
    state, once its chunks returned.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.started = set()
        self.done = {}

    def search(self, state, history, rollouts):
        self.started.add(state[0])
        super().search(state, history, 10**12 if state[0] == 1.0 else rollouts)
        self.done[state[0]] = self.done.get(state[0], 0) + self.last_rollouts


class FailingUCT(UCT):
    def search(self, state, history, rollouts):
        raise FloatingPointError("the planner broke")


def realtime(model, planner_class=UCT, **options):
    planner = planner_class(CHAIN.num_actions, max_time=None, seed=1)
    planner.set_model(model)
    return RealTimePlanner(model, planner, **options)


def chain_experience(s):
    return Experience([float(s)], 1, float(s == 3), [float(s + 1)], s == 3)


@pytest.mark.parametrize("wait", [True, False])
def test_actions_keep_coming_while_a_slow_model_update_runs(wait):
    model = SlowModel(CHAIN, seed=1)
    model.hold = True
    rt = realtime(model, period=0.01, wait=wait)
    try:
        rt.submit([chain_experience(0)], [()])
        assert model.started.wait(30)
        for _ in range(20):
            rt.act(np.array([0.0]), (), time.perf_counter())
            assert model.finished == 0  # this action came while the update was under way
        assert rt.stats.updates == 0
        model.release.set()
        rt.drain()
        assert model.finished == 1 and rt.stats.updates == 1
    finally:
        model.release.set()
        rt.close()


def test_the_deadline_does_not_wait_for_a_chunk_under_way():
    rt = realtime(FactoredModel(CHAIN, seed=1), StallingUCT, period=0.5, wait=True)
    try:
        rt.act(np.array([0.0]), (), time.perf_counter())  # compiles; then plans from 0
        started = time.perf_counter()
        action = rt.act(np.array([1.0]), (), started)
        took = time.perf_counter() - started
        # the action left by the first chunk from 1, at the 0.5 s deadline, not after the stall
        assert took < StallingUCT.STALL / 2, took
        assert rt.planner.chunks_from_1 == 2  # the stalling chunk was under way
        assert action in range(CHAIN.num_actions)
    finally:
        rt.close()


@pytest.mark.parametrize("wait", [True, False])
def test_an_action_interrupts_a_chunk_that_outlasts_its_deadline(wait):
    rt = realtime(FactoredModel(CHAIN, seed=1), HugeChunkUCT, period=0.2, wait=wait)

    def act_at(s):
        acting = threading.Thread(
            target=rt.act, args=(np.array([s]), (), time.perf_counter()), daemon=True)
        acting.start()
        acting.join(30)  # a chunk from 1 alone would run for hours
        assert not acting.is_alive(), f"the action at {s} waited for the chunk"

    def wait_for(condition):
        deadline = time.perf_counter() + 30
        while not condition() and time.perf_counter() < deadline:
            time.sleep(0.01)
        return condition()

    try:
        rt.act(np.array([0.0]), (), time.perf_counter())  # compiles; then plans from 0
        act_at(1.0)
        assert wait_for(lambda: 1.0 in rt.planner.started)  # a chunk from 1 is under way
        act_at(2.0)
        assert wait_for(lambda: rt.planner.done.get(2.0)), "no planning after an interrupt"
        assert 1.0 in rt.planner.done  # the chunk from 1 returned: it was interrupted
    finally:
        rt.close()  # interrupts the chunk under way too


def test_an_error_in_the_model_thread_stops_the_agent_with_it():
    model = SlowModel(CHAIN, seed=1)
    model.fail = True
    rt = realtime(model, period=0.01)
    try:
        rt.submit([chain_experience(0)], [()])
        with pytest.raises(WorkerError, match="the learner broke"):
            for _ in range(1000):
                rt.act(np.array([0.0]), (), time.perf_counter())
        assert background_threads() == []  # the planning thread was stopped too
        with pytest.raises(WorkerError, match="the learner broke"):
            rt.submit([chain_experience(1)], [()])
    finally:
        rt.close()


def test_an_error_in_the_planning_thread_reaches_the_acting_thread():
    rt = realtime(FactoredModel(CHAIN, seed=1), FailingUCT, period=0.01)
    try:
        with pytest.raises(WorkerError, match="the planner broke") as info:
            for _ in range(1000):
                rt.act(np.array([0.0]), (), time.perf_counter())
        assert isinstance(info.value.__cause__, FloatingPointError)
        assert background_threads() == []
    finally:
        rt.close()


def test_the_planner_only_sees_complete_read_only_snapshots():
    model = SlowModel(CHAIN, seed=1)
    rt = realtime(model, RecordingUCT, period=0.002, wait=False)
    try:
        rng = np.random.default_rng(0)
        for step in range(300):  # training and planning race each other
            s = int(rng.integers(4))
            rt.submit([chain_experience(s)], [()])
            rt.act(np.array([float(s)]), (), time.perf_counter())
            if step % 50 == 0:
                rt.drain()
        rt.drain()
        rt.act(np.array([0.0]), (), time.perf_counter())
        time.sleep(0.05)
        rt.act(np.array([0.0]), (), time.perf_counter())
    finally:
        rt.close()
    taken = rt.planner.taken
    generations = [packed.generation for packed, _, _ in taken]
    assert len(taken) >= 2 and generations == sorted(set(generations))
    for packed, ints, floats in taken:
        # the model thread's own pack of that generation (no copy), unchanged since
        built, built_ints, built_floats = model.packs[packed.generation]
        assert packed is built
        assert np.array_equal(packed.ints, built_ints) and np.array_equal(ints, built_ints)
        assert np.array_equal(packed.floats, built_floats)
        assert np.array_equal(floats, built_floats)
        views = [a for a in packed.views if isinstance(a, np.ndarray)]
        assert not any(a.flags.writeable for a in [packed.ints, packed.floats, *views])


def test_immediate_mode_answers_without_waiting_for_the_period():
    # a period of an hour: an action that waited for it would end the test by timeout
    with chain_agent(rollouts=0, actrate=1 / 3600, immediate=True) as agent:
        agent.first_action(np.array([0.0]))
        agent.next_action(0.0, np.array([1.0]))
        assert agent._realtime.stats.updates <= 1  # noqa: SLF001


def car_rewards(planner, episodes, seed=1):
    """Return the reward of each car2to5 episode of texplore (5 M5 trees averaged, history 2,
    100 rollouts: docs/benchmarks.md's car2to5 command)."""
    env = make("car2to5", seed=0)
    bins = ",".join(str(b) for b in env.planner_bins)
    agent = ModelBasedAgent(env.description, model="m5tree", nmodels=5, combo="average",
                            history=2, bins=bins, rollouts=100, planner=planner, seed=seed)
    rewards = []
    try:
        agent.seed_with(env.seed_experiences())
        for _ in range(episodes):
            env.reset()
            action, total = agent.first_action(env.sensation()), 0.0
            for step in range(1, 101):  # the release's cap for the car tasks
                reward = env.apply(action)
                total += reward
                if env.terminal():
                    agent.last_action(reward)
                    break
                state = env.sensation()
                if step == 100:
                    agent.next_action(reward, state)
                else:
                    action = agent.next_action(reward, state)
            rewards.append(total)
    finally:
        agent.close()
    return rewards


@pytest.mark.timeout(600)
def test_paralleluct_learns_the_car_as_the_sequential_agent_does():
    parallel = car_rewards("paralleluct", 2)
    sequential = car_rewards("uct", 2)
    # docs/benchmarks.md: from episode 2 on, every seed drives at 5 m/s (-164 to -270)
    assert parallel[1] > -300, parallel
    learned = [next((i for i, r in enumerate(rs) if r > -300), len(rs))
               for rs in (parallel, sequential)]
    assert learned[0] <= learned[1] + 1, (parallel, sequential)
