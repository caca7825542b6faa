import numpy as np
import pytest

from rl_agent.registry import make_agent
from rl_common import Agent, EnvDescription, Environment
from rl_env.registry import make
from rl_experiment import resolve, runner, trial
from rl_experiment.runner import episodes, in_episodes, steps


class Corridor(Environment):
    """Cells 0..length; action 1 moves right, 0 stays; reward -1 per step; ends at the end."""

    def __init__(self, length, episodic=True):
        super().__init__(EnvDescription(2, [0.0], [float(length)], 0.0, 1.0, episodic, False))
        self.length, self.pos = length, 0

    def sensation(self):
        return np.array([float(self.pos)])

    def _apply(self, action):
        self.pos += action
        return -1.0

    def terminal(self):
        return self.episodic and self.pos >= self.length

    def reset(self):
        self.pos = 0


class Recorder(Agent):
    """Always takes ``action``; records every call; may raise at a given call."""

    def __init__(self, action=1, fail_at=None, error=KeyboardInterrupt):
        self.action, self.calls, self.closed = action, [], False
        self.fail_at, self.error = fail_at, error

    def _record(self, *call):
        self.calls.append(call)
        if len(self.calls) == self.fail_at:
            raise self.error

    def first_action(self, state):
        self._record("first", state.tolist())
        return self.action

    def next_action(self, reward, state):
        self._record("next", reward, state.tolist())
        return self.action

    def last_action(self, reward):
        self._record("last", reward)

    def truncate(self, reward, state):
        self._record("truncate", reward, state.tolist())

    def seed_with(self, experiences):
        self._record("seed", len(experiences))

    def close(self):
        self.closed = True


def test_episode_ends_at_terminal_with_last_action():
    agent = Recorder()
    (episode,) = episodes(Corridor(3), agent, 1, max_steps=10)
    assert (episode.episode, episode.reward, episode.steps) == (1, -3.0, 3)
    assert agent.calls == [("first", [0.0]), ("next", -1.0, [1.0]), ("next", -1.0, [2.0]),
                           ("last", -1.0)]


def test_episode_at_the_cap_is_truncated_then_restarts():
    agent = Recorder(action=0)
    result = list(episodes(Corridor(3), agent, 2, max_steps=4))
    assert [(e.episode, e.reward, e.steps) for e in result] == [(1, -4.0, 4), (2, -4.0, 4)]
    one = ["first"] + ["next"] * 3 + ["truncate"]
    assert [c[0] for c in agent.calls] == one + one
    assert agent.calls[4] == ("truncate", -1.0, [0.0])
    assert all(e.seconds >= 0 for e in result)


class TimeLimited(Corridor):
    """A corridor whose own time limit truncates episodes after ``limit`` steps."""

    def __init__(self, length, limit):
        super().__init__(length)
        self.limit, self.taken = limit, 0

    def _apply(self, action):
        self.taken += 1
        return super()._apply(action)

    def terminal(self):
        return super().terminal() or self.truncated()

    def truncated(self):
        return self.taken >= self.limit and not super().terminal()

    def reset(self):
        super().reset()
        self.taken = 0


def test_an_environment_time_limit_is_a_truncation_not_a_terminal_state():
    agent = Recorder()
    (episode,) = episodes(TimeLimited(5, limit=2), agent, 1, max_steps=10)
    assert episode.steps == 2
    assert agent.calls[-1] == ("truncate", -1.0, [2.0])
    agent = Recorder()
    list(episodes(TimeLimited(2, limit=2), agent, 1, max_steps=10))  # ends in the goal
    assert agent.calls[-1] == ("last", -1.0)


def test_a_truncated_episode_does_not_teach_q_learning_a_terminal_state():
    # Q starts at 5 everywhere; the cut's update bootstraps from the next state's 5
    # (a terminal update would move Q(0, stay) toward -1 alone).
    agent = make_agent("qlearner", Corridor(3).description, seed=0, initialvalue=5.0,
                       epsilon=0.0, alpha=0.5, gamma=0.9)
    list(episodes(Corridor(3), agent, 1, max_steps=1))
    q = agent.q.row((0.0,))
    assert np.isclose(q.min(), 5.0 + 0.5 * (-1.0 + 0.9 * 5.0 - 5.0)), q


def test_steps_are_one_step_episodes_of_one_endless_run():
    agent = Recorder()
    result = list(steps(Corridor(100, episodic=False), agent, 5))
    assert [(e.episode, e.reward, e.steps) for e in result] == [(n, -1.0, 1) for n in range(1, 6)]
    assert [c[0] for c in agent.calls] == ["first"] + ["next"] * 4


@pytest.mark.parametrize(
    "name,expected",
    [("taxi", True), ("fuelworld", True), ("car2to7", True), ("carrandom", True),
     ("stocks", False), ("lightworld", False)],
)
def test_which_domains_run_in_episodes(name, expected):
    assert in_episodes(name) is expected
    if not expected:
        assert not make(name).description.episodic


def fake_build(agent, env):
    return lambda config, seed: (env, agent)


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_trial_closes_the_agent_when_interrupted_or_failing(monkeypatch, error):
    agent = Recorder(fail_at=6, error=error)
    monkeypatch.setattr(runner, "build", fake_build(agent, Corridor(3)))
    run = trial(resolve("qlearner", "taxi", {}, nepisodes=5), 1)
    with pytest.raises(error):
        list(run)
    assert agent.closed


def test_trial_closes_the_agent_when_the_caller_stops(monkeypatch):
    agent = Recorder()
    monkeypatch.setattr(runner, "build", fake_build(agent, Corridor(3)))
    run = trial(resolve("qlearner", "taxi", {}, nepisodes=5), 1)
    next(run)
    assert not agent.closed
    run.close()
    assert agent.closed


def test_seed_experiences_go_to_the_agent_once_before_the_first_episode(monkeypatch):
    agent = Recorder()
    env = make("fuelworld", seed=1)
    monkeypatch.setattr(runner, "build", fake_build(agent, env))
    list(trial(resolve("qlearner", "fuelworld", {}, nepisodes=2), 1))
    assert [c for c in agent.calls if c[0] == "seed"] == [("seed", 4)]
    assert agent.calls[0] == ("seed", 4) and agent.closed


def test_car_tasks_run_in_episodes_of_100_steps():
    result = list(trial(resolve("qlearner", "car2to7", {}, nepisodes=3), 1))
    assert [e.steps for e in result] == [100, 100, 100]


def test_stocks_runs_nepisodes_steps():
    result = list(trial(resolve("sarsa", "stocks", {"nsectors": 2}, nepisodes=25), 4))
    assert len(result) == 25 and {e.steps for e in result} == {1}
    assert all(abs(e.reward) <= 6 for e in result)


def test_seeding_rule_env_seed_and_agent_seed_plus_one():
    env = make("taxi", seed=5)
    agent = make_agent("qlearner", env.description, seed=6)
    expected = [e[1:3] for e in episodes(env, agent, 5, 1000)]
    assert [e[1:3] for e in trial(resolve("qlearner", "taxi", {}, nepisodes=5), 5)] == expected


def test_prints_reports_every_call(capsys):
    list(trial(resolve("qlearner", "fuelworld", {}, nepisodes=1, prints=True), 1))
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "seeded with 4 experiences"
    assert err[1].startswith("first state [") and "-> action" in err[1]
    assert all(line.startswith("reward ") for line in err[2:])
    assert err[-1].endswith("terminal") or err[-1].endswith("truncated")


def test_car_tasks_plan_on_the_release_grid_unless_told_otherwise():
    car, taxi = make("car2to7", seed=0), make("taxi", seed=0)
    defaults = {"nstates": 0, "bins": ""}
    assert runner.with_planner_grid(car, defaults)["bins"] == "12,120,4,10"
    assert runner.with_planner_grid(car, {"nstates": 10, "bins": ""})["bins"] == ""
    assert runner.with_planner_grid(car, {"nstates": 0, "bins": "0,0,0,0"})["bins"] == "0,0,0,0"
    assert runner.with_planner_grid(car, {"alpha": 0.3}) == {"alpha": 0.3}  # no bins option
    assert runner.with_planner_grid(taxi, defaults) == defaults
    config = resolve("texplore", "car2to7", {}, nepisodes=1, seeds=(0,))
    _, agent = runner.build(config, 0)
    try:
        assert agent.planner.discretizer.bins.tolist() == [12, 120, 4, 10]
    finally:
        agent.close()
