import numpy as np
import pytest

from rl_env.envs.lightworld import (
    EAST,
    NORTH,
    PICKUP,
    PRESS,
    ROOMS,
    SOUTH,
    WEST,
    LightWorld,
)

STEP = {NORTH: (1, 0), EAST: (0, 1), WEST: (0, -1), SOUTH: (-1, 0)}


def place(env, ns, ew, key=None):
    env.ns, env.ew = ns, ew
    if key is not None:
        env.key = key


def walk(env, ns, ew):
    """Walk inside the current room to the inside cell (ns, ew); return the rewards."""
    room = ROOMS[env.room]
    rewards = []
    if not room.interior(env.ns, env.ew):  # step in from a wall cell first
        inward = (NORTH if env.ns == 0 else SOUTH if env.ns == room.height - 1
                  else EAST if env.ew == 0 else WEST)
        rewards.append(env.apply(inward))
    while env.ns != ns:
        rewards.append(env.apply(NORTH if ns > env.ns else SOUTH))
    while env.ew != ew:
        rewards.append(env.apply(EAST if ew > env.ew else WEST))
    assert (env.ns, env.ew) == (ns, ew)
    return rewards


def step_into_wall(env, cell):
    """From the inside neighbour of the wall cell ``cell``, step into it."""
    room = ROOMS[env.room]
    ns, ew = cell
    inside = (min(max(ns, 1), room.height - 2), min(max(ew, 1), room.width - 2))
    rewards = walk(env, *inside)
    move = next(a for a, d in STEP.items() if (inside[0] + d[0], inside[1] + d[1]) == cell)
    rewards.append(env.apply(move))
    assert (env.ns, env.ew) == cell
    return rewards


def solve_room(env):
    """Fetch the key, open the door and leave; return the rewards."""
    room = ROOMS[env.room]
    rewards = []
    if room.has_key:
        rewards += walk(env, *env.key)
        rewards.append(env.apply(PICKUP))
    rewards += step_into_wall(env, room.lock)
    rewards.append(env.apply(PRESS))
    rewards += step_into_wall(env, room.door)
    rewards.append(env.apply(room.exit_direction()))
    return rewards


def test_description():
    env = LightWorld(seed=0)
    assert env.num_actions == 6 and not env.episodic and env.stochastic
    assert env.min_state.tolist() == [0] * 17
    assert env.max_state.tolist() == [8, 8, 1, 1, 3] + [10] * 12
    assert (env.min_reward, env.max_reward) == (0.0, 10.0)
    assert LightWorld(stochastic=False).description.title == "Light World (deterministic)"


def test_sensors():
    env = LightWorld(stochastic=False, seed=0)
    place(env, 3, 3, key=(5, 1))  # room 0: lock (2, 6), door (5, 6)
    s = env.sensation()
    assert s[:5].tolist() == [3, 3, 0, 0, 0]
    assert s[5:9].tolist() == [8, 0, 8, 0]  # key: 2 north, 2 west
    assert s[9:13].tolist() == [0, 7, 0, 9]  # lock: 3 east, 1 south
    assert s[13:].tolist() == [0, 0, 0, 0]  # the door is dark while closed
    env.door_open = True
    assert env.sensation()[13:].tolist() == [8, 7, 0, 0]
    place(env, 5, 1)  # on the key's row and column: both directions of each axis light up
    assert env.sensation()[5:9].tolist() == [10, 10, 10, 10]
    env.have_key = True
    assert env.sensation()[5:9].tolist() == [0, 0, 0, 0]


def test_key_lock_door_sequence():
    env = LightWorld(stochastic=False, seed=0)
    place(env, 3, 3, key=(4, 2))
    assert env.apply(PRESS) == 0.0 and not env.door_open  # not on the lock
    step_into_wall(env, (2, 6))
    assert env.apply(PRESS) == 0.0 and not env.door_open  # on the lock but without the key
    walk(env, 4, 3)
    assert env.apply(PICKUP) == 0.0 and not env.have_key  # next to the key
    walk(env, 4, 2)
    assert env.apply(PICKUP) == 0.0 and env.have_key
    step_into_wall(env, (2, 6))
    assert env.apply(PRESS) == 0.0 and env.door_open
    step_into_wall(env, (5, 6))
    assert env.apply(EAST) == 10.0
    s = env.sensation()
    assert s[:5].tolist() == [3, 0, 0, 0, 1]  # room 1, at its entry in the west wall
    assert ROOMS[1].interior(*env.key)


def test_walls():
    env = LightWorld(stochastic=False, seed=0)
    place(env, 1, 1)
    for action in (SOUTH, WEST):
        env.apply(action)
        assert (env.ns, env.ew) == (1, 1)
    place(env, 6, 5)
    for action in (NORTH, EAST):
        env.apply(action)
        assert (env.ns, env.ew) == (6, 5)
    place(env, 2, 6)  # in the lock, inside the east wall
    for action in (NORTH, SOUTH, EAST):
        env.apply(action)
        assert (env.ns, env.ew) == (2, 6)
    env.apply(WEST)
    assert (env.ns, env.ew) == (2, 5)
    place(env, 5, 6)  # in the closed door: no way out
    assert env.apply(EAST) == 0.0 and (env.room, env.ns, env.ew) == (0, 5, 6)


def test_tour_of_all_rooms_returns_to_room_zero():
    env = LightWorld(stochastic=False, seed=1)
    total = 0.0
    for room, entry in ((1, (3, 0)), (2, (7, 1)), (3, (3, 6)), (0, (0, 2))):
        rewards = solve_room(env)
        assert rewards[-1] == 10.0 and sum(rewards) == 10.0
        total += sum(rewards)
        assert (env.room, env.ns, env.ew) == (room, *entry)
        assert not env.door_open and env.have_key == (room == 2)  # room 2 has no key
    assert total == 40.0 and not env.terminal()


def test_start_and_key_cells_are_random_inside_room_zero():
    env = LightWorld(stochastic=False, seed=2)
    starts, keys = set(), set()
    for _ in range(1000):
        env.reset()
        s = env.sensation()
        assert s[2:5].tolist() == [0, 0, 0] and ROOMS[0].interior(env.ns, env.ew)
        starts.add((env.ns, env.ew))
        keys.add(env.key)
    assert len(starts) == 30 and len(keys) == 30  # all 6 x 5 inside cells


def test_move_noise_is_90_5_5():
    env = LightWorld(seed=3)
    counts = {(4, 3): 0, (3, 4): 0, (3, 2): 0}
    n = 20000
    for _ in range(n):
        place(env, 3, 3)
        env.apply(NORTH)
        counts[(env.ns, env.ew)] += 1
    assert abs(counts[(4, 3)] / n - 0.9) < 0.01
    assert abs(counts[(3, 4)] / n - 0.05) < 0.006 and abs(counts[(3, 2)] / n - 0.05) < 0.006


def test_pickup_and_press_fail_10_percent():
    env = LightWorld(seed=4)
    n, picked, pressed = 5000, 0, 0
    for _ in range(n):
        place(env, 4, 2, key=(4, 2))
        env.have_key = False
        env.apply(PICKUP)
        picked += env.have_key
        place(env, 2, 6)
        env.have_key, env.door_open = True, False
        env.apply(PRESS)
        pressed += env.door_open
    assert abs(picked / n - 0.9) < 0.015 and abs(pressed / n - 0.9) < 0.015


def test_same_seed_same_run():
    def run(seed):
        env, rng, out = LightWorld(seed=seed), np.random.default_rng(9), []
        for _ in range(2000):
            out.append((env.apply(int(rng.integers(6))), *env.sensation()))
        return out

    assert run(3) == run(3)
    assert run(3) != run(4)


@pytest.mark.parametrize("stochastic", [False, True])
def test_long_random_run_in_range_and_never_terminal(stochastic):
    env, rng = LightWorld(stochastic=stochastic, seed=5), np.random.default_rng(0)
    rooms, total = set(), 0.0
    for _ in range(5000):
        # a random walk that favours pick-up and press, so doors open now and then
        total += env.apply(int(rng.choice(6, p=[0.15, 0.15, 0.15, 0.15, 0.2, 0.2])))
        s = env.sensation()
        assert np.all(s >= env.min_state) and np.all(s <= env.max_state)
        assert not env.terminal()
        rooms.add(env.room)
        if env.room == 3:  # hurry through the last room so that room 0 comes round again
            env.have_key = env.door_open = True
            place(env, *ROOMS[3].door)
            while env.room == 3:
                total += env.apply(ROOMS[3].exit_direction())  # a slip stays in the door
    assert rooms == {0, 1, 2, 3} and total >= 40.0
    assert env.seed_experiences() == []
