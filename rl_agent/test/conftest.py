"""Helpers shared by the rl_agent tests: deterministic Taxi sweeps and searches, a 5-state chain.

Plain functions are imported with ``from conftest import ...``; fixtures need no import.
"""

from collections import deque

import numpy as np
import pytest

from rl_common import EnvDescription, Environment, Experience
from rl_env.envs.taxi import Taxi

# The 5-state chain of the model-free agent tests: states 0..4, actions 0 left and 1 right.
CHAIN = EnvDescription(2, [0.0], [4.0], 1.0, 1.0, True, False, "chain")


def chain_episode(agent, cap=100):
    """Run one episode of a 5-state chain (0 left, 1 right, +1 on reaching 4); return steps."""
    pos = 0
    action = agent.first_action(np.array([0.0]))
    for step in range(1, cap + 1):
        pos = max(0, pos - 1) if action == 0 else pos + 1
        if pos == 4:
            agent.last_action(1.0)
            return step
        action = agent.next_action(0.0, np.array([float(pos)]))
    return cap


def greedy_chain(agent):
    """Return the greedy action of a tabular agent in chain states 0..3."""
    return [int(np.argmax(agent.q.row((float(s),)))) for s in range(4)]


def taxi_sweep():
    """Every deterministic Taxi state (passenger not at its destination) x action.

    Returns the environment's description and one ``Experience`` per state-action pair.
    """
    env = Taxi(stochastic=False, seed=0)
    out = []
    for ns in range(5):
        for ew in range(5):
            for passenger in range(5):
                for destination in range(4):
                    if passenger == destination:
                        continue
                    for action in range(6):
                        env.ns, env.ew, env.passenger, env.destination = (
                            ns,
                            ew,
                            passenger,
                            destination,
                        )
                        state = env.sensation()
                        reward = env.apply(action)
                        out.append(
                            Experience(state, action, reward, env.sensation(), env.terminal())
                        )
    return env.description, out


@pytest.fixture(scope="session")
def sweep():
    """``taxi_sweep()``, built once per session; treat it as read-only."""
    return taxi_sweep()


def taxi_optimal_steps(state):
    """Fewest steps to deliver the passenger in deterministic Taxi (breadth-first search)."""
    env = Taxi(stochastic=False, seed=0)
    start = tuple(int(v) for v in state)
    seen, frontier = {start}, deque([(start, 0)])
    while frontier:
        s, n = frontier.popleft()
        for action in range(6):
            env.ns, env.ew, env.passenger, env.destination = s
            env.apply(action)
            if env.terminal():
                return n + 1
            nxt = tuple(int(v) for v in env.sensation())
            if nxt not in seen:
                seen.add(nxt)
                frontier.append((nxt, n + 1))
    raise AssertionError("unreachable")


def taxi_rewards(agent, episodes=300, cap=200, seed=5):
    """Run ``agent`` for episodes of deterministic Taxi; return each episode's total reward."""
    env = Taxi(stochastic=False, seed=seed)
    totals = []
    for _ in range(episodes):
        env.reset()
        total, action = 0.0, agent.first_action(env.sensation())
        for _ in range(cap):
            reward = env.apply(action)
            total += reward
            if env.terminal():
                agent.last_action(reward)
                break
            action = agent.next_action(reward, env.sensation())
        totals.append(total)
    return np.array(totals)


class Corridor(Environment):
    """Cells 0..6, start at 0; action 1 moves right, 0 left; reaching 6 ends with +10."""

    def __init__(self, *, seed=None):
        super().__init__(EnvDescription(2, [0.0], [6.0], 10.0, 11.0, True, False), seed=seed)
        self.pos = 0

    def sensation(self):
        return np.array([float(self.pos)])

    def _apply(self, action):
        self.pos = max(0, self.pos - 1) if action == 0 else self.pos + 1
        return 10.0 if self.pos == 6 else -1.0

    def terminal(self):
        return self.pos == 6

    def reset(self):
        self.pos = 0


def run_episodes(agent, env, episodes, cap=60):
    lengths = []
    for _ in range(episodes):
        env.reset()
        action = agent.first_action(env.sensation())
        steps = 0
        while steps < cap:
            steps += 1
            reward = env.apply(action)
            if env.terminal():
                agent.last_action(reward)
                break
            action = agent.next_action(reward, env.sensation())
        lengths.append(steps)
    return lengths
