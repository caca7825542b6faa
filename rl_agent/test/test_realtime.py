"""The real-time architecture: threads' lifecycle, errors, deadlines, model swaps, learning."""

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


def chain_agent(**options):
    options = {"model": "c45tree", "planner": "paralleluct", "rollouts": 50, "seed": 3,
               **options}
    return ModelBasedAgent(CHAIN, **options)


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


def test_no_thread_outlives_its_agent_over_100_cycles():
    before = threading.active_count()
    for _ in range(100):
        agent = chain_agent()
        agent.close()
        agent.close()  # idempotent
    assert threading.active_count() == before


def test_paralleluct_learns_the_chain():
    with chain_agent() as agent:
        steps = [chain_episode(agent) for _ in range(6)]
    assert steps[-1] == 4, steps  # the shortest path: right, four times


class SlowModel(FactoredModel):
    """A factored model whose updates take ``delay`` seconds (or raise, if told to)."""

    delay = 0.0
    fail = False

    def update(self, experiences, histories=None):
        if self.fail:
            raise RuntimeError("the learner broke")
        time.sleep(self.delay)
        return super().update(experiences, histories)


def realtime(model, **options):
    planner = UCT(CHAIN.num_actions, max_time=None, seed=1)
    planner.set_model(model)
    return RealTimePlanner(model, planner, **options)


def test_the_deadline_holds_while_a_slow_model_update_runs():
    model = SlowModel(CHAIN, seed=1)
    model.delay = 2.0
    rt = realtime(model, period=0.05)
    try:
        rt.submit([Experience([0.0], 1, 0.0, [1.0], False)], [()])
        time.sleep(0.05)  # the update is under way
        late = []
        for _ in range(5):
            start = time.perf_counter()
            rt.act(np.array([0.0]), (), start)
            late.append(time.perf_counter() - start - 0.05)
        assert rt.stats.updates == 0  # still training
        # generous: the update alone would make each action 2 s late
        assert max(late) < 0.5, late
    finally:
        rt.close()


def test_an_error_in_the_model_thread_stops_the_agent_with_it():
    model = SlowModel(CHAIN, seed=1)
    model.fail = True
    rt = realtime(model, period=0.01)
    try:
        rt.submit([Experience([0.0], 1, 0.0, [1.0], False)], [()])
        with pytest.raises(WorkerError, match="the learner broke"):
            for _ in range(200):
                rt.act(np.array([0.0]), (), time.perf_counter())
    finally:
        rt.close()


def test_the_planner_plans_on_published_snapshots_only():
    model = FactoredModel(CHAIN, seed=1)
    rt = realtime(model, period=0.01, rollouts=20)
    try:
        for s in range(4):
            rt.submit([Experience([float(s)], 1, float(s == 3), [float(s + 1)], s == 3)], [()])
        rt.drain()
        rt.act(np.array([0.0]), (), time.perf_counter())  # the planner takes the new model
        published = rt.planner._snapshot  # noqa: SLF001
        assert published is model.packed  # the model thread's packed arrays, not a copy
        assert rt.stats.changes >= 1 and rt.stats.rollouts >= 20
    finally:
        rt.close()


def test_immediate_mode_answers_without_waiting_for_the_period():
    with chain_agent(rollouts=0, actrate=0.5, immediate=True) as agent:
        start = time.perf_counter()
        agent.first_action(np.array([0.0]))
        agent.next_action(0.0, np.array([1.0]))
        assert time.perf_counter() - start < 1.0  # the period is 2 s
