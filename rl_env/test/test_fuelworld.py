import numpy as np
import pytest

from rl_env.envs.fuelworld import DELTAS, FUEL_GOAL, NE, NW, SE, SW, E, FuelWorld, N, S, W


def place(env, ns, ew, energy):
    env.ns, env.ew, env.energy = ns, ew, energy


def test_description():
    env = FuelWorld(seed=0)
    assert env.num_actions == 8 and env.episodic and env.stochastic
    assert env.min_state.tolist() == [0, 0, -1] and env.max_state.tolist() == [20, 30, 60]
    assert (env.min_reward, env.max_reward) == (-400.0, 0.0)
    assert "Fuel World" in env.description.title
    assert "high-variance" in FuelWorld(highvar=True).description.title
    assert not FuelWorld(stochastic=False).stochastic


@pytest.mark.parametrize(
    "action,delta,reward",
    [(N, (1, 0), -1.0), (NE, (1, 1), -1.4), (E, (0, 1), -1.0), (SE, (-1, 1), -1.4),
     (S, (-1, 0), -1.0), (SW, (-1, -1), -1.4), (W, (0, -1), -1.0), (NW, (1, -1), -1.4)],
)
def test_moves_and_step_costs(action, delta, reward):
    env = FuelWorld(stochastic=False, seed=0)
    place(env, 10, 10, 30)
    assert env.apply(action) == pytest.approx(reward)
    assert env.sensation().tolist() == [10 + delta[0], 10 + delta[1], 29]
    assert DELTAS[action] == delta


def test_diagonal_at_the_border_keeps_the_free_component():
    env = FuelWorld(stochastic=False, seed=0)
    place(env, 20, 30, 30)
    env.apply(NE)
    assert (env.ns, env.ew) == (20, 30)
    env.apply(SE)
    assert (env.ns, env.ew) == (19, 30)
    place(env, 5, 0, 30)
    assert env.apply(SW) == pytest.approx(-1.4)
    assert (env.ns, env.ew) == (4, 0)
    place(env, 0, 12, 30)
    env.apply(S)
    assert (env.ns, env.ew) == (0, 12)


@pytest.mark.parametrize("ew", range(10))
def test_fuel_row_costs_and_refuel(ew):
    env = FuelWorld(stochastic=False, seed=0)
    place(env, 0, ew, 10)
    assert env.apply(N) == -21.0 - ew % 5  # the cost is for the cell the step starts on
    assert env.sensation().tolist() == [1, ew, 29]
    place(env, 20, ew, 10)
    assert env.apply(S) == -18.0 - ew % 5
    assert env.sensation().tolist() == [19, ew, 29]
    high = FuelWorld(highvar=True, stochastic=False, seed=0)
    place(high, 0, ew, 10)
    assert high.apply(NE) == -13.0 - 5 * (ew % 5)
    place(high, 20, ew, 10)
    assert high.apply(SW) == -10.0 - 5 * (ew % 5)


def test_energy_is_capped_at_60_and_refills_while_on_the_row():
    env = FuelWorld(stochastic=False, seed=0)
    place(env, 20, 3, 45)
    env.apply(E)
    assert env.energy == 60
    env.apply(E)
    assert env.energy == 60
    place(env, 1, 3, 5)
    env.apply(S)  # arriving on the row does not refuel
    assert (env.ns, env.energy) == (0, 4)


def test_running_dry_ends_the_episode():
    env = FuelWorld(stochastic=False, seed=0)
    place(env, 10, 10, 1)
    assert env.apply(E) == -1.0 and not env.terminal()
    assert env.apply(E) == -400.0 and env.terminal()
    assert env.sensation().tolist() == [10, 12, -1]
    place(env, 0, 10, 0)  # on a fuel row the tank refills first
    assert env.apply(N) == -21.0 and env.energy == 19


def test_goal_ends_the_episode_with_the_step_cost():
    env = FuelWorld(stochastic=False, seed=0)
    place(env, 10, 23, 5)
    assert env.apply(NE) == pytest.approx(-1.4)
    assert env.terminal() and env.sensation().tolist() == [11, 24, 4]
    place(env, 10, 24, 0)
    assert env.apply(N) == -400.0 and env.terminal()  # empty on arrival still costs -400


def test_reset_ranges():
    env = FuelWorld(seed=1)
    starts = np.array([(env.reset(), env.sensation())[1] for _ in range(3000)])
    for feature, (lo, hi) in enumerate(((7, 12), (0, 4), (14, 18))):
        values = starts[:, feature]
        assert values.min() == lo and values.max() == hi
        counts = np.bincount(values.astype(int) - lo)
        assert counts.min() > 0.7 * len(values) / (hi - lo + 1)


def test_seed_experiences():
    env = FuelWorld(seed=2)
    before = env.sensation().tolist()
    for _ in range(50):
        goal, row0, row20, empty = env.seed_experiences()
        assert goal.next_state[:2].tolist() == list(FUEL_GOAL) and goal.terminal
        assert goal.reward == (-1.0 if goal.action % 2 == 0 else -1.4)
        assert 2 <= goal.state[2] <= 40 and goal.next_state[2] == goal.state[2] - 1
        for seed, ns, base in ((row0, 0, -21.0), (row20, 20, -18.0)):
            ew, energy = seed.state[1:]
            assert seed.state[0] == ns and 1 <= ew <= 29 and 2 <= energy <= 40
            assert seed.reward == base - ew % 5 and not seed.terminal
            assert seed.next_state[2] == min(energy + 19, 60)
            d = DELTAS[seed.action]
            assert seed.next_state[:2].tolist() == [min(max(ns + d[0], 0), 20), ew + d[1]]
        assert 1 <= empty.state[0] <= 19 and 1 <= empty.state[1] <= 22
        assert empty.state[2] == 0 and empty.next_state[2] == -1
        assert empty.reward == -400.0 and empty.terminal
    assert env.sensation().tolist() == before
    actions = {env.seed_experiences()[0].action for _ in range(200)}
    assert actions == set(range(8))
    high = FuelWorld(highvar=True, seed=3).seed_experiences()[1]
    assert high.reward == -13.0 - 5 * (high.state[1] % 5)


def run(seed, **options):
    env, actions, out = FuelWorld(seed=seed, **options), np.random.default_rng(9), []
    out.append([e.next_state.tolist() for e in env.seed_experiences()])
    for _ in range(400):
        if env.terminal():
            env.reset()
        out.append((env.apply(int(actions.integers(8))), *env.sensation()))
    return out


def test_same_seed_same_run():
    assert run(3) == run(3)
    assert run(3) != run(4)
    assert run(3, stochastic=False)[1:] != run(3)[1:]


@pytest.mark.parametrize("action,left,right", [(N, NE, NW), (E, SE, NE), (NW, N, W)])
def test_move_noise_slips_to_neighbouring_directions(action, left, right):
    env = FuelWorld(seed=5)
    n, counts = 20000, {}
    for _ in range(n):
        place(env, 10, 10, 30)
        env.apply(action)
        delta = (env.ns - 10, env.ew - 10)
        counts[delta] = counts.get(delta, 0) + 1
    assert set(counts) == {DELTAS[action], DELTAS[left], DELTAS[right]}
    assert abs(counts[DELTAS[action]] / n - 0.8) < 0.015
    assert abs(counts[DELTAS[left]] / n - 0.1) < 0.01
    assert abs(counts[DELTAS[right]] / n - 0.1) < 0.01


def test_deterministic_has_no_noise():
    env = FuelWorld(stochastic=False, seed=6)
    for _ in range(300):
        place(env, 10, 10, 30)
        env.apply(SE)
        assert (env.ns, env.ew) == (9, 11)


def test_sensations_and_rewards_stay_in_range():
    for highvar in (False, True):
        env = FuelWorld(highvar=highvar, seed=8)
        actions = np.random.default_rng(1)
        ends = 0
        for _ in range(10000):
            if env.terminal():
                env.reset()
                ends += 1
            r = env.apply(int(actions.integers(8)))
            assert env.min_reward <= r <= env.max_reward
            s = env.sensation()
            assert np.all(s >= env.min_state) and np.all(s <= env.max_state)
        assert ends > 100
