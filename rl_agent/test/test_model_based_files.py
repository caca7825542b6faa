from collections import deque

import numpy as np
import pytest

from conftest import Corridor, run_episodes
from rl_agent import make_agent
from rl_agent.agents.model_based import FORMAT
from rl_agent.models.rmax import RMaxModel
from rl_agent.planners.mbs import MBS
from rl_agent.planners.value_iteration import ValueIteration
from rl_common import EnvDescription, Environment, Experience


class DelayedCollect(Corridor):
    """Cells 0..6; actions left, right, collect, taking effect ``delay`` steps after they
    are chosen (no move before). Collecting on cell 3 ends with +10, elsewhere costs -5."""

    def __init__(self, delay, *, seed=None):
        super().__init__(seed=seed)
        self.description = EnvDescription(3, [0.0], [6.0], 10.0, 15.0, True, False)
        self.delay = delay
        self.queue = deque()
        self.done = False

    def _apply(self, action):
        self.queue.append(action)
        if len(self.queue) <= self.delay:
            return -1.0
        effective = self.queue.popleft()
        if effective == 2:
            self.done = self.pos == 3
            return 10.0 if self.done else -5.0
        self.pos = min(6, max(0, self.pos + (1 if effective == 1 else -1)))
        return -1.0

    def terminal(self):
        return self.done

    def reset(self):
        super().reset()
        self.queue.clear()
        self.done = False


class Grid(Environment):
    """A 5 x 5 open grid, start (0, 0), goal (4, 4) pays +10; every other step -1."""

    MOVES = ((1, 0), (-1, 0), (0, 1), (0, -1))

    def __init__(self):
        super().__init__(EnvDescription(4, [0.0, 0.0], [4.0, 4.0], 10.0, 11.0, True, False))
        self.pos = (0, 0)

    def sensation(self):
        return np.array(self.pos, dtype=float)

    def _apply(self, action):
        dx, dy = self.MOVES[action]
        self.pos = (min(4, max(0, self.pos[0] + dx)), min(4, max(0, self.pos[1] + dy)))
        return 10.0 if self.terminal() else -1.0

    def terminal(self):
        return self.pos == (4, 4)

    def reset(self):
        self.pos = (0, 0)


def episode_actions(agent, env, steps=12):
    env.reset()
    out = [agent.first_action(env.sensation())]
    for _ in range(steps):
        reward = env.apply(out[-1])
        if env.terminal():
            agent.last_action(reward)
            break
        out.append(agent.next_action(reward, env.sensation()))
    return out


def test_rmax_explores_every_pair_then_takes_the_shortest_path():
    env = Grid()
    agent = make_agent("rmax", env.description, seed=0, m=1, gamma=0.95)
    lengths = run_episodes(agent, env, 10, cap=400)
    known = sum(
        agent.model.model.visits(np.array([x, y], dtype=float), a) >= 1
        for x in range(5) for y in range(5) for a in range(4)
    )
    assert lengths[0] > 8  # the first episode explores instead of heading for the goal
    assert known >= 90  # of the 96 pairs outside the goal cell: systematic exploration
    assert lengths[-3:] == [8, 8, 8], lengths


def test_mbs_learns_a_delayed_task():
    env = DelayedCollect(2)
    agent = make_agent("rmax", env.description, seed=0, planner="mbs", history=2, gamma=0.9)
    lengths = run_episodes(agent, env, 25, cap=80)
    # 2 steps of delay, 3 moves, collect: chosen on cell 1, it takes effect on cell 3
    assert lengths[-3:] == [6, 6, 6], lengths


def test_without_mbs_the_delayed_task_is_not_learned():
    env = DelayedCollect(2)
    agent = make_agent("rmax", env.description, seed=0, gamma=0.9)
    lengths = run_episodes(agent, env, 25, cap=80)
    assert lengths[-3:] != [6, 6, 6], lengths


def test_mbs_relabels_with_the_effective_action_and_rolls_forward():
    model = RMaxModel(2, n_features=1, m=1)
    mbs = MBS(ValueIteration(2, gamma=0.9, seed=0), delay=2)
    mbs.set_model(model)
    mbs.set_first()
    e = [Experience(np.array([0.0]), a, -1.0, np.array([0.0]), False) for a in (1, 0, 1)]
    assert mbs.effective(e[0]) is None and mbs.effective(e[1]) is None
    assert mbs.effective(e[2]).action == 1  # the action chosen two steps earlier
    model.update([Experience(np.array([0.0]), 0, -1.0, np.array([1.0]), False),
                  Experience(np.array([1.0]), 1, -1.0, np.array([3.0]), False)])
    # pending actions are now [0, 1]: 0 -> 1 -> 3
    assert mbs.predicted_state(np.array([0.0])).tolist() == [3.0]
    mbs.set_first()
    assert mbs.predicted_state(np.array([0.0])).tolist() == [0.0]
    with pytest.raises(ValueError, match="delay"):
        MBS(ValueIteration(2), delay=0)


@pytest.mark.parametrize(
    "name,options",
    [
        ("texplore", {"rollouts": 60, "gamma": 0.9}),
        ("rmax", {"gamma": 0.9}),
        ("texplore", {"rollouts": 30, "history": 2, "gamma": 0.9}),
    ],
)
def test_two_loads_of_one_file_act_the_same(tmp_path, name, options):
    env = Corridor()
    saver = make_agent(name, env.description, seed=3, **options)
    run_episodes(saver, env, 4)
    path = tmp_path / "agent.npz"
    saver.save(path)
    loaded = []
    for _ in range(2):
        agent = make_agent(name, env.description, seed=11, **options)
        agent.load(path)
        loaded.append(episode_actions(agent, env))
    assert loaded[0] == loaded[1]
    assert env.terminal()  # the loaded agent reaches the goal


def test_rmax_load_acts_as_the_saver(tmp_path):
    env = Corridor()
    saver = make_agent("rmax", env.description, seed=3, gamma=0.9)
    run_episodes(saver, env, 6)
    path = tmp_path / "rmax.npz"
    saver.save(path)
    agent = make_agent("rmax", env.description, seed=4, gamma=0.9)
    agent.load(path)
    cell = np.array([2.0])
    assert agent.model.model.visits(cell, 1) == saver.model.model.visits(cell, 1)
    assert episode_actions(agent, env) == episode_actions(saver, env) == [1] * 6


def test_seed_experiences_are_saved_too(tmp_path):
    env = Corridor()
    agent = make_agent("rmax", env.description, seed=0)
    seed = [Experience(np.array([5.0]), 1, 10.0, np.array([6.0]), True)]
    agent.seed_with(seed)
    agent.save(tmp_path / "a.npz")
    with np.load(tmp_path / "a.npz", allow_pickle=False) as f:
        assert f["states"].tolist() == [[5.0]] and f["terminals"].tolist() == [True]
        assert FORMAT in str(f["header"])


def test_bad_files_are_clear_errors(tmp_path):
    env = Corridor()
    agent = make_agent("texplore", env.description, seed=0, rollouts=10)
    with pytest.raises(FileNotFoundError, match="no model-based agent file"):
        agent.load(tmp_path / "missing.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a model-based agent .npz"):
        agent.load(tmp_path / "junk.npz")
    qlearner = make_agent("qlearner", env.description, seed=0)
    run_episodes(qlearner, env, 1)
    qlearner.save(tmp_path / "q.npz")
    with pytest.raises(ValueError, match="does not declare format"):
        agent.load(tmp_path / "q.npz")
    run_episodes(agent, env, 1)
    agent.save(tmp_path / "ok.npz")
    with pytest.raises(ValueError, match="history"):
        make_agent("texplore", env.description, history=1, rollouts=5).load(tmp_path / "ok.npz")
    with np.load(tmp_path / "ok.npz", allow_pickle=False) as f:
        arrays = dict(f)
    arrays["actions"] = arrays["actions"] + 7
    with open(tmp_path / "bad.npz", "wb") as f:
        np.savez(f, **arrays)
    with pytest.raises(ValueError, match="action is outside"):
        agent.load(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="does not declare format"):
        make_agent("savedpolicy", env.description, filename=str(tmp_path / "ok.npz"))
