import numpy as np
import pytest

from rl_common import InvalidActionError
from rl_env.envs.grid import EAST, NORTH, SOUTH, WEST
from rl_env.envs.taxi import IN_TAXI, LANDMARKS, PICKUP, PUTDOWN, TAXI_WALLS, Taxi


def place(env, ns, ew, passenger, destination):
    env.ns, env.ew, env.passenger, env.destination = ns, ew, passenger, destination


def test_description():
    env = Taxi(seed=0)
    assert env.num_actions == 6 and env.episodic and env.stochastic
    assert env.min_state.tolist() == [0, 0, 0, 0] and env.max_state.tolist() == [4, 4, 4, 3]
    assert (env.min_reward, env.max_reward) == (-10.0, 20.0)
    assert not Taxi(stochastic=False).stochastic


@pytest.mark.parametrize(
    "ns,ew,direction",
    [(0, 0, EAST), (1, 1, WEST), (0, 2, EAST), (1, 3, WEST), (3, 1, EAST), (4, 2, WEST),
     (4, 4, NORTH), (0, 2, SOUTH), (2, 0, WEST), (2, 4, EAST)],
)
def test_walls_and_border_block(ns, ew, direction):
    env = Taxi(stochastic=False, seed=0)
    place(env, ns, ew, 0, 1)
    assert env.apply(direction) == -1.0
    assert (env.ns, env.ew) == (ns, ew)


def test_open_moves():
    env = Taxi(stochastic=False, seed=0)
    place(env, 2, 0, 0, 1)
    env.apply(EAST)
    assert (env.ns, env.ew) == (2, 1)  # row 2 has no walls
    env.apply(NORTH)
    assert (env.ns, env.ew) == (3, 1)
    env.apply(SOUTH)
    env.apply(WEST)
    assert (env.ns, env.ew) == (2, 0)
    assert TAXI_WALLS.blocked(3, 2, WEST) and not TAXI_WALLS.blocked(2, 2, WEST)


def test_pickup_putdown_rewards_and_terminal():
    env = Taxi(stochastic=False, seed=0)
    place(env, 1, 1, 0, 1)
    assert env.apply(PICKUP) == -10.0 and env.passenger == 0  # not at the passenger
    assert env.apply(PUTDOWN) == -10.0  # no passenger in the taxi
    env.ns, env.ew = LANDMARKS[0]
    assert env.apply(PICKUP) == -1.0 and env.passenger == IN_TAXI
    assert env.apply(PICKUP) == -10.0  # already in the taxi
    assert env.apply(PUTDOWN) == -10.0 and env.passenger == IN_TAXI  # wrong landmark
    env.ns, env.ew = LANDMARKS[1]
    assert not env.terminal()
    assert env.apply(PUTDOWN) == 20.0
    assert env.terminal() and env.sensation().tolist() == [0, 3, 1, 1]
    with pytest.raises(InvalidActionError):
        env.apply(NORTH)


def test_reset_distribution():
    env = Taxi(seed=1)
    starts = []
    for _ in range(2000):
        env.reset()
        s = env.sensation()
        assert s[2] != s[3] and s[2] < IN_TAXI
        starts.append(s)
    starts = np.array(starts)
    for feature, n in ((0, 5), (1, 5), (2, 4), (3, 4)):
        counts = np.bincount(starts[:, feature].astype(int), minlength=n)
        assert counts.min() > 0.7 * len(starts) / n


def test_same_seed_same_run():
    def run(seed):
        env, rng, out = Taxi(seed=seed), np.random.default_rng(9), []
        for _ in range(300):
            if env.terminal():
                env.reset()
            out.append((env.apply(int(rng.integers(6))), *env.sensation()))
        return out

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_move_noise_is_80_10_10():
    env = Taxi(seed=5)
    outcomes = {"ns+": 0, "ew+": 0, "ew-": 0}
    n = 20000
    for _ in range(n):
        place(env, 2, 2, 0, 1)
        env.apply(NORTH)
        key = "ns+" if env.ns == 3 else ("ew+" if env.ew == 3 else "ew-")
        outcomes[key] += 1
    assert abs(outcomes["ns+"] / n - 0.8) < 0.015
    assert abs(outcomes["ew+"] / n - 0.1) < 0.01 and abs(outcomes["ew-"] / n - 0.1) < 0.01


def test_fickle_passenger_changes_destination_30_percent():
    env = Taxi(seed=6)
    changed = 0
    n = 5000
    for _ in range(n):
        place(env, *LANDMARKS[0], 0, 1)
        env.apply(PICKUP)
        moved = False
        while not moved:  # the first move that succeeds may change the destination
            before = (env.ns, env.ew)
            env.apply(SOUTH)
            moved = (env.ns, env.ew) != before
        changed += env.destination != 1
        dest_after_first = env.destination
        for _ in range(3):
            env.apply(EAST)
        assert env.destination == dest_after_first  # only the first successful move
    assert abs(changed / n - 0.3) < 0.025


def test_deterministic_never_fickle():
    env = Taxi(stochastic=False, seed=7)
    place(env, *LANDMARKS[0], 0, 1)
    env.apply(PICKUP)
    env.apply(SOUTH)
    assert env.destination == 1 and (env.ns, env.ew) == (3, 0)
