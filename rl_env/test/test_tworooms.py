from collections import deque

import numpy as np
import pytest

from rl_env.envs.grid import EAST, NORTH, SOUTH, WEST
from rl_env.envs.tworooms import NO_OP, TWO_ROOMS_GOAL, TWO_ROOMS_WALLS, TwoRooms


def test_description():
    env = TwoRooms(seed=0)
    assert env.num_actions == 4 and env.episodic and env.stochastic
    assert env.min_state.tolist() == [0, 0] and env.max_state.tolist() == [4, 10]
    assert (env.min_reward, env.max_reward) == (-1.0, 0.0)
    assert "Two Rooms" in env.description.title
    assert "delay 3" in TwoRooms(delay=3).description.title
    assert not TwoRooms(stochastic=False).stochastic
    with pytest.raises(ValueError, match="delay"):
        TwoRooms(delay=-1)


def test_only_the_doorway_joins_the_rooms():
    seen, todo = {(0, 10)}, deque([(0, 10)])
    while todo:
        cell = todo.popleft()
        for direction in range(4):
            nxt = TWO_ROOMS_WALLS.move(*cell, direction)
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    cells = {(ns, ew) for ns in range(5) for ew in range(11)}
    assert seen == cells - {(ns, 5) for ns in (0, 1, 3, 4)}
    blocked = {(ns, ew): TWO_ROOMS_WALLS.blocked(ns, ew, EAST) for ns in range(5) for ew in (4,)}
    assert blocked == {(0, 4): True, (1, 4): True, (2, 4): False, (3, 4): True, (4, 4): True}
    assert TWO_ROOMS_WALLS.blocked(2, 5, NORTH) and TWO_ROOMS_WALLS.blocked(2, 5, SOUTH)


def test_through_the_doorway_to_the_goal():
    env = TwoRooms(stochastic=False, seed=0)
    env.ns, env.ew = 2, 6
    path = [NORTH, SOUTH, WEST, NORTH, SOUTH, WEST, WEST, WEST, WEST, SOUTH]
    rewards = [env.apply(a) for a in path]
    assert rewards == [-1.0] * 9 + [0.0]
    assert (env.ns, env.ew) == TWO_ROOMS_GOAL and env.terminal()


def test_reset_covers_the_east_room():
    env = TwoRooms(seed=1)
    cells = set()
    for _ in range(2000):
        env.reset()
        ns, ew = env.sensation()
        assert 0 <= ns <= 4 and 6 <= ew <= 10
        cells.add((ns, ew))
    assert len(cells) == 25


def test_seed_experiences():
    env = TwoRooms(seed=2)
    before = env.sensation().tolist()
    goal, door = env.seed_experiences()
    assert (goal.state.tolist(), goal.action, goal.reward) == ([2, 1], SOUTH, 0.0)
    assert goal.next_state.tolist() == [1, 1] and goal.terminal
    assert (door.state.tolist(), door.action, door.reward) == ([2, 6], WEST, -1.0)
    assert door.next_state.tolist() == [2, 5] and not door.terminal
    assert env.sensation().tolist() == before
    assert len(TwoRooms(delay=2, seed=2).seed_experiences()) == 2


@pytest.mark.parametrize("delay", [1, 2, 5])
def test_delay_queues_actions(delay):
    env = TwoRooms(delay=delay, stochastic=False, seed=0)
    assert env.pending_actions == (NO_OP,) * delay
    env.ns, env.ew = 2, 8
    plan = [NORTH, EAST, SOUTH, WEST, WEST, NORTH, SOUTH, WEST]
    cells = []
    for action in plan:
        assert env.apply(action) == -1.0
        cells.append((env.ns, env.ew))
    # nothing happens for `delay` steps, then the plan runs from (2, 8) one step at a time
    expected, here = [(2, 8)] * delay, (2, 8)
    for action in plan[: len(plan) - delay]:
        here = TWO_ROOMS_WALLS.move(*here, action)
        expected.append(here)
    assert cells == expected
    assert env.pending_actions == tuple(plan[-delay:])


def test_delay_effect_appears_exactly_d_steps_later():
    env = TwoRooms(delay=3, stochastic=False, seed=0)
    env.ns, env.ew = 2, 8
    env.apply(NORTH)
    for _ in range(2):
        env.apply(NORTH)  # these still carry out the initial no-ops
        assert (env.ns, env.ew) == (2, 8)
    env.apply(SOUTH)  # third step after the NORTH: it takes effect now
    assert (env.ns, env.ew) == (3, 8)


def test_reset_clears_the_queue():
    env = TwoRooms(delay=2, stochastic=False, seed=0)
    env.apply(NORTH)
    env.apply(EAST)
    assert env.pending_actions == (NORTH, EAST)
    env.reset()
    assert env.pending_actions == (NO_OP, NO_OP)
    start = (env.ns, env.ew)
    env.apply(WEST)
    env.apply(WEST)
    assert (env.ns, env.ew) == start  # the old NORTH and EAST were dropped
    assert TwoRooms(seed=0).pending_actions == ()


def test_same_seed_same_run():
    def run(seed, delay=0):
        env, actions, out = TwoRooms(delay=delay, seed=seed), np.random.default_rng(9), []
        for _ in range(400):
            if env.terminal():
                env.reset()
            out.append((env.apply(int(actions.integers(4))), *env.sensation()))
        return out

    assert run(3) == run(3) and run(3, delay=2) == run(3, delay=2)
    assert run(3) != run(4)


def test_move_noise_is_80_10_10():
    env = TwoRooms(seed=5)
    n, counts = 20000, {}
    for _ in range(n):
        env.ns, env.ew = 2, 8
        env.apply(WEST)
        counts[(env.ns, env.ew)] = counts.get((env.ns, env.ew), 0) + 1
    assert set(counts) == {(2, 7), (3, 8), (1, 8)}
    assert abs(counts[(2, 7)] / n - 0.8) < 0.015
    assert abs(counts[(3, 8)] / n - 0.1) < 0.01 and abs(counts[(1, 8)] / n - 0.1) < 0.01


def test_sensations_stay_in_range():
    for delay in (0, 3):
        env = TwoRooms(delay=delay, seed=8)
        actions = np.random.default_rng(1)
        for _ in range(10000):
            if env.terminal():
                env.reset()
            assert env.apply(int(actions.integers(4))) in (-1.0, 0.0)
            s = env.sensation()
            assert np.all(s >= env.min_state) and np.all(s <= env.max_state)
