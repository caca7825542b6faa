import numpy as np
import pytest

from rl_env.envs.energyrooms import STATIONS, EnergyRooms
from rl_env.envs.fourrooms import FourRooms
from rl_env.envs.grid import EAST, NORTH, SOUTH, WEST


def place(env, ns, ew, energy):
    env.ns, env.ew, env.energy = ns, ew, energy


def test_description():
    env = EnergyRooms(seed=0)
    assert isinstance(env, FourRooms)
    assert env.num_actions == 4 and env.episodic and env.stochastic
    assert env.min_state.tolist() == [0, 0, 0] and env.max_state.tolist() == [10, 10, 10]
    assert (env.min_reward, env.max_reward) == (-2.0, 0.0)
    assert "Energy Rooms" in env.description.title
    assert not EnergyRooms(stochastic=False).stochastic


def test_reset_full_energy_in_north_west_room():
    env = EnergyRooms(seed=1)
    cells = set()
    for _ in range(2000):
        env.reset()
        ns, ew, energy = env.sensation()
        assert energy == 10 and 6 <= ns <= 10 and 0 <= ew <= 4
        cells.add((ns, ew))
    assert len(cells) == 25


def test_energy_drains_then_costs_two():
    env = EnergyRooms(stochastic=False, seed=0)
    place(env, 8, 0, 3)
    rewards = [env.apply(NORTH) for _ in range(4)]  # (9,0), (10,0), then the north border
    assert rewards == [-1.0, -1.0, -2.0, -2.0]
    assert env.sensation().tolist() == [10, 0, 0]  # never below 0


@pytest.mark.parametrize("station", sorted(STATIONS))
def test_stations_refill_before_the_move(station):
    env = EnergyRooms(stochastic=False, seed=0)
    place(env, *station, 0)
    assert env.apply(WEST) == -1.0
    assert env.sensation().tolist() == [station[0], station[1] - 1, 10]
    # arriving at a station does not refill: the step from it does
    place(env, station[0], station[1] - 1, 1)
    assert env.apply(EAST) == -2.0 and env.energy == 0
    assert env.apply(EAST) == -1.0 and env.energy == 10


def test_goal_reward_is_zero_even_when_empty():
    env = EnergyRooms(stochastic=False, seed=0)
    place(env, 1, 9, 0)
    assert env.apply(EAST) == 0.0 and env.terminal()
    assert env.sensation().tolist() == [1, 10, 0]


def test_walls_are_the_four_rooms_map():
    env = EnergyRooms(stochastic=False, seed=0)
    for ns, ew, direction in ((6, 4, EAST), (1, 5, NORTH), (4, 0, NORTH), (4, 8, WEST)):
        place(env, ns, ew, 5)
        env.apply(direction)
        assert (env.ns, env.ew, env.energy) == (ns, ew, 4)
    place(env, 5, 1, 5)
    env.apply(SOUTH)
    assert (env.ns, env.ew) == (4, 1)


def test_stochastic_energy_use_is_80_percent_and_moves_are_noisy():
    env = EnergyRooms(seed=4)
    n, spent, straight = 20000, 0, 0
    for _ in range(n):
        place(env, 8, 2, 5)
        env.apply(NORTH)
        spent += env.energy == 4
        straight += (env.ns, env.ew) == (9, 2)
    assert abs(spent / n - 0.8) < 0.015
    assert abs(straight / n - 0.8) < 0.015


def test_same_seed_same_run():
    def run(seed):
        env, actions, out = EnergyRooms(seed=seed), np.random.default_rng(9), []
        for _ in range(400):
            if env.terminal():
                env.reset()
            out.append((env.apply(int(actions.integers(4))), *env.sensation()))
        return out

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_sensations_stay_in_range():
    env = EnergyRooms(seed=8)
    actions = np.random.default_rng(1)
    rewards = set()
    for _ in range(20000):
        if env.terminal():
            env.reset()
        rewards.add(env.apply(int(actions.integers(4))))
        s = env.sensation()
        assert np.all(s >= env.min_state) and np.all(s <= env.max_state)
    assert rewards <= {-2.0, -1.0, 0.0} and -2.0 in rewards
    assert env.seed_experiences() == []
