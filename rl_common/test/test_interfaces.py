import numpy as np
import pytest

from rl_common import Agent, EnvDescription, Environment, InvalidActionError


class Chain(Environment):
    """Three cells in a row; action 1 moves right, 0 left; the right end is terminal."""

    def __init__(self, *, seed=None):
        super().__init__(EnvDescription(2, [0.0], [2.0], 1.0, 1.0, True, False), seed=seed)
        self.pos = 0

    def sensation(self):
        return np.array([float(self.pos)])

    def _apply(self, action):
        self.pos = max(0, self.pos - 1) if action == 0 else self.pos + 1
        return 1.0 if self.pos == 2 else 0.0

    def terminal(self):
        return self.pos == 2

    def reset(self):
        self.pos = 0


def test_apply_validates_and_leaves_state_unchanged():
    env = Chain()
    for bad in (2, -1, 1.0, True, "1"):
        with pytest.raises(InvalidActionError):
            env.apply(bad)
        assert env.pos == 0
    assert env.apply(np.int64(1)) == 0.0
    assert env.apply(1) == 1.0 and env.terminal()
    with pytest.raises(InvalidActionError, match="reset"):
        env.apply(0)
    assert env.pos == 2
    env.reset()
    assert env.apply(1) == 0.0


def test_description_properties():
    env = Chain(seed=3)
    assert env.num_actions == 2 and env.episodic and not env.stochastic
    assert env.min_reward == 0.0 and env.max_reward == 1.0
    assert env.min_state.tolist() == [0.0] and env.max_state.tolist() == [2.0]
    assert env.seed_experiences() == []


def test_reseed_replays_the_stream():
    env = Chain(seed=4)
    first = env.rng.random(3)
    env.reseed(4)
    assert np.array_equal(env.rng.random(3), first)


class Recorder(Agent):
    def __init__(self):
        self.closed = False
        self.steps = []

    def first_action(self, state):
        return 0

    def next_action(self, reward, state):
        self.steps.append((reward, state.tolist()))
        return 1

    def last_action(self, reward):
        pass

    def close(self):
        self.closed = True


def test_agent_defaults_and_context_manager(tmp_path):
    with Recorder() as agent:
        agent.seed_with([])
        with pytest.raises(NotImplementedError, match="no learned state"):
            agent.save(tmp_path / "x")
        with pytest.raises(NotImplementedError, match="no learned state"):
            agent.load(tmp_path / "x")
        agent.truncate(-1.0, np.array([2.0]))  # learnt as a step that goes on
        assert agent.steps == [(-1.0, [2.0])]
    assert agent.closed
    assert not Chain().truncated()  # environments without a time limit never truncate
