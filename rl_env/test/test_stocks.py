import numpy as np
import pytest

from rl_env.envs.stocks import Stocks


def place(env, owned, rising):
    env.owned = np.array(owned, dtype=bool)
    env.rising = np.array(rising, dtype=bool)


def test_description():
    env = Stocks(seed=0)
    assert env.num_actions == 4 and not env.episodic and env.stochastic
    assert env.min_state.tolist() == [0] * 12 and env.max_state.tolist() == [1] * 12
    assert (env.min_reward, env.max_reward) == (-9.0, 9.0)
    small = Stocks(nsectors=2, nstocks=4, stochastic=False, seed=0)
    assert small.num_actions == 3 and small.description.num_states == 10
    assert (small.min_reward, small.max_reward) == (-8.0, 8.0)
    assert "2 sectors x 4 stocks" in small.description.title and not small.stochastic
    with pytest.raises(ValueError):
        Stocks(nsectors=0)
    with pytest.raises(ValueError):
        Stocks(nstocks=0)


def test_sensation_layout():
    env = Stocks(nsectors=2, nstocks=3, seed=0)
    place(env, [1, 0], [[0, 1, 1], [1, 0, 0]])
    assert env.sensation().tolist() == [1, 0, 0, 1, 1, 1, 0, 0]
    assert env.sensation().dtype == np.float64


def test_toggle_then_reward_from_current_prices():
    env = Stocks(stochastic=False, seed=0)
    rising = [[1, 1, 0], [0, 0, 0], [1, 1, 1]]
    place(env, [0, 0, 0], rising)
    assert env.apply(3) == 0.0 and env.owned.tolist() == [False] * 3  # do nothing
    place(env, [0, 0, 0], rising)
    assert env.apply(0) == 1.0 and env.owned.tolist() == [True, False, False]
    place(env, [1, 0, 1], rising)
    assert env.apply(1) == 1.0 - 3.0 + 3.0
    place(env, [1, 1, 1], rising)
    assert env.apply(2) == 1.0 - 3.0  # sold the rising sector before it paid


def test_deterministic_prices_follow_the_majority():
    env = Stocks(stochastic=False, seed=0)
    place(env, [0, 0, 0], [[1, 1, 0], [1, 0, 0], [1, 1, 1]])
    env.apply(3)
    assert env.rising.tolist() == [[True] * 3, [False] * 3, [True] * 3]
    even = Stocks(nsectors=1, nstocks=2, stochastic=False, seed=0)
    place(even, [1], [[1, 0]])
    assert even.apply(1) == 0.0
    assert even.rising.tolist() == [[False, False]]  # 0.1 + 0.8 / 2 = 0.5 is not > 0.5
    assert even.apply(1) == -2.0


@pytest.mark.parametrize("n_rising,p", [(0, 0.1), (1, 0.1 + 0.8 / 3), (2, 0.1 + 1.6 / 3), (3, 0.9)])
def test_rise_probability(n_rising, p):
    env = Stocks(nsectors=1, nstocks=3, seed=4)
    n, rises = 7000, 0
    for _ in range(n):
        place(env, [0], [[i < n_rising for i in range(3)]])
        env.apply(1)
        rises += int(env.rising.sum())
    assert abs(rises / (3 * n) - p) < 0.015


def test_sectors_move_independently_of_each_other():
    env = Stocks(nsectors=2, nstocks=3, seed=5)
    n, rises = 5000, np.zeros(2)
    for _ in range(n):
        place(env, [0, 0], [[1, 1, 1], [0, 0, 0]])
        env.apply(2)
        rises += env.rising.mean(axis=1)
    assert abs(rises[0] / n - 0.9) < 0.015 and abs(rises[1] / n - 0.1) < 0.015


def test_reset_draws_uniform_bits():
    env = Stocks(seed=1)
    total = np.zeros(12)
    for _ in range(4000):
        env.reset()
        s = env.sensation()
        assert set(s.tolist()) <= {0.0, 1.0}
        total += s
    assert np.all(np.abs(total / 4000 - 0.5) < 0.04)


def test_same_seed_same_run():
    def run(seed, **options):
        env, actions, out = Stocks(seed=seed, **options), np.random.default_rng(9), []
        for _ in range(300):
            out.append((env.apply(int(actions.integers(env.num_actions))), *env.sensation()))
        return out

    assert run(3) == run(3)
    assert run(3) != run(4)
    assert run(3, stochastic=False) == run(3, stochastic=False)


def test_never_terminal_and_in_range():
    env = Stocks(nsectors=3, nstocks=2, seed=8)
    actions = np.random.default_rng(1)
    rewards = set()
    for _ in range(20000):
        assert not env.terminal()
        r = env.apply(int(actions.integers(env.num_actions)))
        assert env.min_reward <= r <= env.max_reward and r == int(r)
        rewards.add(r)
        s = env.sensation()
        assert np.all(s >= env.min_state) and np.all(s <= env.max_state)
    assert not env.terminal()
    assert max(rewards) >= 4 and min(rewards) <= -4
    assert env.seed_experiences() == []
