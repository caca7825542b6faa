from collections import deque

import numpy as np
import pytest

from rl_env.envs.fourrooms import FOUR_ROOMS_GOAL, FOUR_ROOMS_WALLS, FourRooms
from rl_env.envs.grid import EAST, MOVES, NORTH, SOUTH, WEST, perpendicular_slip, slip


def reachable(walls, start):
    seen, todo = {start: 0}, deque([start])
    while todo:
        cell = todo.popleft()
        for direction in range(4):
            nxt = walls.move(*cell, direction)
            if nxt not in seen:
                seen[nxt] = seen[cell] + 1
                todo.append(nxt)
    return seen


def test_description():
    env = FourRooms(seed=0)
    assert env.num_actions == 4 and env.episodic and env.stochastic
    assert env.min_state.tolist() == [0, 0] and env.max_state.tolist() == [10, 10]
    assert (env.min_reward, env.max_reward) == (-1.0, 0.0)
    assert "Four Rooms" in env.description.title
    assert not FourRooms(stochastic=False).stochastic


def test_map_cells_and_distance():
    dist = reachable(FOUR_ROOMS_WALLS, (10, 0))
    # 121 cells minus the wall cells: column 5 but its two doorways, row 5 west of the
    # middle (but the doorway (5, 1)) and row 4 east of it (but the doorway (4, 8)).
    walls = {(ns, 5) for ns in range(11)} - {(1, 5), (8, 5)}
    walls |= {(5, 0), (5, 2), (5, 3), (5, 4), (4, 6), (4, 7), (4, 9), (4, 10)}
    assert set(dist) == {(ns, ew) for ns in range(11) for ew in range(11)} - walls
    assert len(dist) == 104
    # shortest route from the far corner: via (5, 1) and (1, 5), or via (8, 5) and (4, 8)
    assert dist[FOUR_ROOMS_GOAL] == 19


@pytest.mark.parametrize(
    "ns,ew,direction",
    [(6, 4, EAST), (6, 6, WEST), (0, 4, EAST), (1, 5, NORTH), (1, 5, SOUTH), (8, 5, NORTH),
     (6, 0, SOUTH), (4, 0, NORTH), (5, 1, EAST), (5, 1, WEST), (3, 6, NORTH), (5, 9, SOUTH),
     (4, 8, EAST), (4, 8, WEST), (10, 10, NORTH), (0, 0, SOUTH), (7, 0, WEST), (2, 10, EAST)],
)
def test_walls_block(ns, ew, direction):
    env = FourRooms(stochastic=False, seed=0)
    env.ns, env.ew = ns, ew
    assert env.apply(direction) == -1.0
    assert (env.ns, env.ew) == (ns, ew)


def test_doorways_pass():
    env = FourRooms(stochastic=False, seed=0)
    env.ns, env.ew = 8, 4
    for direction, cell in ((EAST, (8, 5)), (EAST, (8, 6)), (WEST, (8, 5)), (WEST, (8, 4))):
        env.apply(direction)
        assert (env.ns, env.ew) == cell
    env.ns, env.ew = 6, 1
    for direction, cell in ((SOUTH, (5, 1)), (SOUTH, (4, 1)), (NORTH, (5, 1))):
        env.apply(direction)
        assert (env.ns, env.ew) == cell
    env.ns, env.ew = 5, 8
    for direction, cell in ((SOUTH, (4, 8)), (SOUTH, (3, 8))):
        env.apply(direction)
        assert (env.ns, env.ew) == cell
    env.ns, env.ew = 1, 4
    for direction, cell in ((EAST, (1, 5)), (EAST, (1, 6))):
        env.apply(direction)
        assert (env.ns, env.ew) == cell


def test_goal_reward_and_terminal():
    env = FourRooms(stochastic=False, seed=0)
    env.ns, env.ew = 1, 8
    assert env.apply(EAST) == -1.0 and not env.terminal()
    assert env.apply(EAST) == 0.0 and env.terminal()
    assert env.sensation().tolist() == [1, 10]
    env.reset()
    assert not env.terminal()


def test_reset_covers_the_north_west_room():
    env = FourRooms(seed=1)
    starts = []
    for _ in range(3000):
        env.reset()
        starts.append(tuple(env.sensation().astype(int)))
    counts = {cell: starts.count(cell) for cell in set(starts)}
    assert set(counts) == {(ns, ew) for ns in range(6, 11) for ew in range(5)}
    assert min(counts.values()) > 0.6 * len(starts) / 25


def run(env_factory, seed, steps=400):
    env, actions, out = env_factory(seed), np.random.default_rng(9), []
    for _ in range(steps):
        if env.terminal():
            env.reset()
        out.append((env.apply(int(actions.integers(env.num_actions))), *env.sensation()))
    return out


def test_same_seed_same_run():
    assert run(lambda s: FourRooms(seed=s), 3) == run(lambda s: FourRooms(seed=s), 3)
    assert run(lambda s: FourRooms(seed=s), 3) != run(lambda s: FourRooms(seed=s), 4)


def test_deterministic_moves_exactly():
    env = FourRooms(stochastic=False, seed=2)
    for _ in range(200):
        env.ns, env.ew = 8, 2
        env.apply(NORTH)
        assert (env.ns, env.ew) == (9, 2)


@pytest.mark.parametrize("direction", [NORTH, SOUTH, EAST, WEST])
def test_move_noise_is_80_10_10(direction):
    env = FourRooms(seed=5)
    n, counts = 20000, {}
    for _ in range(n):
        env.ns, env.ew = 8, 2
        env.apply(direction)
        delta = (env.ns - 8, env.ew - 2)
        counts[delta] = counts.get(delta, 0) + 1
    sideways = [MOVES[d] for d in ((EAST, WEST) if direction in (NORTH, SOUTH) else (NORTH, SOUTH))]
    assert set(counts) == {MOVES[direction], *sideways}
    assert abs(counts[MOVES[direction]] / n - 0.8) < 0.015
    for delta in sideways:
        assert abs(counts[delta] / n - 0.1) < 0.01


def test_slip_helpers():
    rng = np.random.default_rng(0)
    draws = [slip(rng, 7, 8, 9) for _ in range(20000)]
    assert abs(draws.count(7) / 20000 - 0.8) < 0.015
    assert abs(draws.count(8) / 20000 - 0.1) < 0.01 and set(draws) == {7, 8, 9}
    assert {perpendicular_slip(rng, EAST) for _ in range(500)} == {EAST, NORTH, SOUTH}


def test_sensations_stay_in_range():
    env = FourRooms(seed=8)
    actions = np.random.default_rng(1)
    for _ in range(20000):
        if env.terminal():
            env.reset()
        assert env.apply(int(actions.integers(4))) in (-1.0, 0.0)
        s = env.sensation()
        assert np.all(s >= env.min_state) and np.all(s <= env.max_state)
        assert s.dtype == np.float64
