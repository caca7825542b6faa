"""Dyna-Q: Q-learning plus updates replayed from a learned tabular model (``dyna``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rl_agent.agents.qlearner import QLearner
from rl_agent.agents.qtable import StateKey, state_key
from rl_common import EnvDescription, Experience
from rl_common.seeding import SeedLike


@dataclass
class _Outcomes:
    """Counts of what followed one state-action pair."""

    count: int = 0
    reward_sum: float = 0.0
    terminal: int = 0
    next_counts: dict[StateKey, int] = field(default_factory=dict)


class Dyna(QLearner):
    """Q-learning that also plans with a count-based model of the transitions it has seen.

    The model keeps, for every state-action pair tried, its visit count, the sum of its
    rewards, how often it ended the episode and how often it led to each next state. Before
    every action (``first_action`` and ``next_action``), ``k`` pairs are drawn uniformly
    from the pairs tried, and each gets the expected Q-learning update under the model:
    ``Q(s, a) += alpha * (mean r + gamma * sum_s' P(s') max_b Q(s', b) - Q(s, a))``, where
    terminal outcomes contribute no future value. Real steps and seed experiences get the
    ordinary Q-learning update and are added to the model.

    Args:
        description: the environment's description.
        alpha: learning rate.
        gamma: discount factor.
        epsilon: probability of a uniformly random action.
        initialvalue: value of every action in a state seen for the first time.
        k: number of model updates before each action.
        seed: seed of the agent's random stream.
    """

    name = "dyna"

    def __init__(
        self,
        description: EnvDescription,
        *,
        alpha: float = 0.3,
        gamma: float = 0.99,
        epsilon: float = 0.1,
        initialvalue: float = 0.0,
        k: int = 1000,
        seed: SeedLike = None,
    ) -> None:
        if k < 0:
            raise ValueError(f"k must be >= 0, got {k}")
        super().__init__(
            description,
            alpha=alpha,
            gamma=gamma,
            epsilon=epsilon,
            initialvalue=initialvalue,
            seed=seed,
        )
        self.k = int(k)
        self._pairs: list[tuple[StateKey, int]] = []
        self._model: dict[tuple[StateKey, int], _Outcomes] = {}

    def options(self) -> dict:
        """Return the agent's options as JSON-ready scalars."""
        return {**super().options(), "k": self.k}

    def record(self, key: StateKey, action: int, reward: float, next_key: StateKey | None) -> None:
        """Add one transition (``next_key`` None if it ended the episode) to the model."""
        pair = (key, action)
        outcomes = self._model.get(pair)
        if outcomes is None:
            outcomes = self._model[pair] = _Outcomes()
            self._pairs.append(pair)
        outcomes.count += 1
        outcomes.reward_sum += float(reward)
        if next_key is None:
            outcomes.terminal += 1
        else:
            outcomes.next_counts[next_key] = outcomes.next_counts.get(next_key, 0) + 1

    def plan(self) -> None:
        """Apply ``k`` model updates to uniformly drawn pairs that have been tried."""
        if not self._pairs:
            return
        for index in self.rng.integers(len(self._pairs), size=self.k):
            key, action = pair = self._pairs[index]
            outcomes = self._model[pair]
            future = sum(n * self.q.row(s).max() for s, n in outcomes.next_counts.items())
            target = (outcomes.reward_sum + self.gamma * future) / outcomes.count
            row = self.q.row(key)
            row[action] += self.alpha * (target - row[action])

    def update(self, experience: Experience) -> None:
        """Add the experience to the model and apply its Q-learning update."""
        key = state_key(experience.state)
        next_key = None if experience.terminal else state_key(experience.next_state)
        self.record(key, experience.action, experience.reward, next_key)
        self.learn(key, experience.action, experience.reward, next_key)

    def first_action(self, state: np.ndarray) -> int:
        """Plan, then return an epsilon-greedy action for the start ``state``."""
        self.plan()
        return self._act(state)

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Learn from the step and model it, plan, then return an epsilon-greedy action."""
        key, action = self._previous()
        next_key = state_key(state)
        self.record(key, action, reward, next_key)
        self.learn(key, action, reward, next_key)
        self.plan()
        return self._act(state)

    def last_action(self, reward: float) -> None:
        """Learn from and model the step that ended the episode."""
        key, action = self._previous()
        self.record(key, action, reward, None)
        super().last_action(reward)

    def _extra(self) -> dict[str, np.ndarray]:
        features = self.description.num_states
        owners, next_states, next_counts = [], [], []
        for i, pair in enumerate(self._pairs):
            for s, n in self._model[pair].next_counts.items():
                owners.append(i)
                next_states.append(s)
                next_counts.append(n)
        return {
            "model_states": np.array([p[0] for p in self._pairs]).reshape(-1, features),
            "model_actions": np.array([p[1] for p in self._pairs], dtype=np.int64),
            "model_counts": np.array([self._model[p].count for p in self._pairs], np.int64),
            "model_reward_sums": np.array([self._model[p].reward_sum for p in self._pairs]),
            "model_terminal": np.array([self._model[p].terminal for p in self._pairs], np.int64),
            "model_next_owner": np.array(owners, dtype=np.int64),
            "model_next_states": np.array(next_states).reshape(-1, features),
            "model_next_counts": np.array(next_counts, dtype=np.int64),
        }

    def _load_extra(self, extra: dict[str, np.ndarray], where: str) -> None:
        """Restore the model saved beside the Q table; a file without one gives none."""
        names = {k for k in extra if k.startswith("model_")}
        if not names:
            self._pairs, self._model = [], {}
            return
        try:
            pairs, model = self._parse_model(extra)
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ValueError(f"malformed Dyna model in {where!r}: {exc}") from None
        self._pairs, self._model = pairs, model

    def _parse_model(
        self, extra: dict[str, np.ndarray]
    ) -> tuple[list[tuple[StateKey, int]], dict[tuple[StateKey, int], _Outcomes]]:
        states, actions = extra["model_states"], extra["model_actions"]
        counts, rewards = extra["model_counts"], extra["model_reward_sums"]
        terminal, owner = extra["model_terminal"], extra["model_next_owner"]
        next_states, next_counts = extra["model_next_states"], extra["model_next_counts"]
        m, t = len(actions), len(owner)
        features = self.description.num_states
        if states.shape != (m, features) or next_states.shape != (t, features):
            raise ValueError("state arrays have the wrong shape")
        if not all(len(a) == m for a in (counts, rewards, terminal)) or len(next_counts) != t:
            raise ValueError("per-pair or per-outcome arrays differ in length")
        if m and (actions.min() < 0 or actions.max() >= self.num_actions or counts.min() < 1):
            raise ValueError("an action is out of range or a count is below 1")
        if t and (owner.min() < 0 or owner.max() >= m or next_counts.min() < 1):
            raise ValueError("an outcome refers to no pair or has a count below 1")
        if not (np.all(np.isfinite(states)) and np.all(np.isfinite(next_states))):
            raise ValueError("states must be finite")
        if not np.all(np.isfinite(rewards)):
            raise ValueError("reward sums must be finite")
        pairs = [(tuple(s), int(a)) for s, a in zip(states.tolist(), actions.tolist(), strict=True)]
        model = {
            p: _Outcomes(int(c), float(r), int(e))
            for p, c, r, e in zip(pairs, counts, rewards, terminal, strict=True)
        }
        if len(model) != m:
            raise ValueError("a state-action pair appears twice")
        for i, s, n in zip(owner.tolist(), next_states.tolist(), next_counts.tolist(), strict=True):
            model[pairs[i]].next_counts[tuple(s)] = int(n)
        for p in pairs:
            o = model[p]
            if o.terminal < 0 or o.terminal + sum(o.next_counts.values()) != o.count:
                raise ValueError("outcome counts do not add up to the visit count")
        return pairs, model
