"""Dyna-Q: Q-learning plus updates replayed from a learned tabular model (``dyna``)."""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from rl_agent.agents.qlearner import QLearner
from rl_agent.agents.qtable import QTable, epsilon_greedy, q_update
from rl_common import EnvDescription, Experience
from rl_common.seeding import SeedLike


class _Model(NamedTuple):
    """The counts of the pairs tried, in the order they were first tried.

    Pair ``p`` is the flat (state row, action) index ``pair_row[p]``; its outcomes other
    than the end of the episode form a list: ``head[p]`` is the first (-1: none),
    ``link[o]`` the one after ``o``, each with its next state's row and count.
    """

    pair_row: np.ndarray
    visits: np.ndarray
    reward_sum: np.ndarray
    terminal: np.ndarray
    head: np.ndarray
    link: np.ndarray
    next_row: np.ndarray
    next_count: np.ndarray


def _empty_model(pairs: int, outcomes: int) -> _Model:
    def ints(n: int) -> np.ndarray:
        return np.zeros(n, dtype=np.int64)

    return _Model(
        ints(pairs), ints(pairs), np.zeros(pairs), ints(pairs), np.full(pairs, -1),
        ints(outcomes), ints(outcomes), ints(outcomes),
    )


def _grown(model: _Model, pairs: int, outcomes: int) -> _Model:
    """Return a copy of ``model`` with room for ``pairs`` pairs and ``outcomes`` outcomes."""
    out = _empty_model(pairs, outcomes)
    for old, new in zip(model, out, strict=True):
        new[: old.size] = old
    return out


@numba.njit(cache=True, nogil=True)
def _record(m, p, reward, nxt, outcomes):
    """Count one visit of pair ``p`` (``nxt`` -1: it ended the episode); return the outcomes.

    A next state not seen after ``p`` before is appended to its list as outcome
    ``outcomes`` (the arrays must have room for it).
    """
    m.visits[p] += 1
    m.reward_sum[p] += reward
    if nxt < 0:
        m.terminal[p] += 1
        return outcomes
    last = -1
    o = m.head[p]
    while o >= 0:
        if m.next_row[o] == nxt:
            m.next_count[o] += 1
            return outcomes
        last = o
        o = m.link[o]
    m.next_row[outcomes] = nxt
    m.next_count[outcomes] = 1
    m.link[outcomes] = -1
    if last < 0:
        m.head[p] = outcomes
    else:
        m.link[last] = outcomes
    return outcomes + 1


@numba.njit(cache=True, nogil=True)
def _replay(q, m, pairs, alpha, gamma):
    """Apply the expected Q-learning update of each pair in ``pairs``, in order."""
    num_actions = q.shape[1]
    for p in pairs:
        future = 0.0
        o = m.head[p]
        while o >= 0:
            future += m.next_count[o] * q[m.next_row[o]].max()
            o = m.link[o]
        target = (m.reward_sum[p] + gamma * future) / m.visits[p]
        s, a = m.pair_row[p] // num_actions, m.pair_row[p] % num_actions
        q[s, a] += alpha * (target - q[s, a])


@numba.njit(cache=True, nogil=True)
def _dyna_step(q, m, p, reward, nxt, outcomes, pairs, alpha, gamma, epsilon, u):
    """Count a real step of pair ``p`` to row ``nxt``, learn from it, replay ``pairs``.

    Returns the epsilon-greedy action in ``nxt`` and the number of outcomes.
    """
    outcomes = _record(m, p, reward, nxt, outcomes)
    num_actions = q.shape[1]
    q_update(q, m.pair_row[p] // num_actions, m.pair_row[p] % num_actions, reward, nxt,
             alpha, gamma)
    _replay(q, m, pairs, alpha, gamma)
    return epsilon_greedy(q, nxt, epsilon, u), outcomes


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
        self._model = _empty_model(64, 64)
        #: pair of each flat (state row, action) index tried.
        self._pair_of: dict[int, int] = {}
        self._outcomes = 0

    @property
    def pairs_tried(self) -> int:
        """Number of (state, action) pairs in the model."""
        return len(self._pair_of)

    def options(self) -> dict:
        """Return the agent's options as JSON-ready scalars."""
        return {**super().options(), "k": self.k}

    def _pair(self, sid: int, action: int) -> int:
        """Return the model's pair of ``(sid, action)``, adding it if new.

        The model then has room for one more outcome.
        """
        row = sid * self.num_actions + action
        p = self._pair_of.get(row)
        m = self._model
        if p is None:
            p = len(self._pair_of)
            if p == m.pair_row.size:
                m = self._model = _grown(m, 2 * p, m.link.size)
            self._pair_of[row] = p
            m.pair_row[p] = row
        if self._outcomes == m.link.size:
            self._model = _grown(m, m.pair_row.size, 2 * self._outcomes)
        return p

    def record(self, sid: int, action: int, reward: float, nxt: int) -> None:
        """Add one transition from row ``sid`` (``nxt`` -1 if it ended the episode)."""
        p = self._pair(sid, action)
        self._outcomes = _record(self._model, p, float(reward), nxt, self._outcomes)

    def _draws(self) -> np.ndarray:
        """Return ``k`` pairs drawn uniformly from those tried (there must be one)."""
        return self.rng.integers(len(self._pair_of), size=self.k)

    def plan(self) -> None:
        """Apply ``k`` model updates to uniformly drawn pairs that have been tried."""
        if self._pair_of:
            _replay(self.q.values, self._model, self._draws(), self.alpha, self.gamma)

    def update(self, experience: Experience) -> None:
        """Add the experience to the model and apply its Q-learning update.

        Raises:
            ValueError: if a state is invalid or the action is out of range.
        """
        sid, action, nxt = self.experience_indices(experience)
        self.record(sid, action, experience.reward, nxt)
        self.learn(sid, action, experience.reward, nxt)

    def first_action(self, state: np.ndarray) -> int:
        """Plan, then return an epsilon-greedy action for the start ``state``."""
        sid = self.state_index(state)
        self.plan()
        return self._act(sid)

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Learn from the step and model it, plan, then return an epsilon-greedy action."""
        prev, action = self._previous()
        sid = self.state_index(state)
        p = self._pair(prev, action)
        action, self._outcomes = _dyna_step(
            self.q.values, self._model, p, float(reward), sid, self._outcomes, self._draws(),
            self.alpha, self.gamma, self.epsilon, self.uniforms.draw(),
        )
        self._last = (sid, int(action))
        return int(action)

    def last_action(self, reward: float) -> None:
        """Learn from and model the step that ended the episode."""
        prev, action = self._previous()
        self.record(prev, action, reward, -1)
        super().last_action(reward)

    def _extra(self) -> dict[str, np.ndarray]:
        features = self.description.num_states
        m, n, keys = self._model, self.num_actions, self.q.keys
        pairs = len(self._pair_of)
        rows = m.pair_row[:pairs]
        owners, next_rows, next_counts = [], [], []
        for p in range(pairs):
            o = m.head[p]
            while o >= 0:
                owners.append(p)
                next_rows.append(int(m.next_row[o]))
                next_counts.append(int(m.next_count[o]))
                o = m.link[o]
        return {
            "model_states": np.array([keys[r] for r in (rows // n).tolist()]).reshape(
                -1, features
            ),
            "model_actions": rows % n,
            "model_counts": m.visits[:pairs].copy(),
            "model_reward_sums": m.reward_sum[:pairs].copy(),
            "model_terminal": m.terminal[:pairs].copy(),
            "model_next_owner": np.array(owners, dtype=np.int64),
            "model_next_states": np.array([keys[r] for r in next_rows]).reshape(-1, features),
            "model_next_counts": np.array(next_counts, dtype=np.int64),
        }

    def _load_extra(self, extra: dict[str, np.ndarray], where: str, table: QTable) -> None:
        """Restore the model saved beside the Q table; a file without one gives none.

        The model's states join ``table`` (at the initial value) if they are not in it.
        """
        names = {k for k in extra if k.startswith("model_")}
        if not names:
            self._model, self._pair_of, self._outcomes = _empty_model(64, 64), {}, 0
            return
        try:
            self._parse_model(extra, table)
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ValueError(f"malformed Dyna model in {where!r}: {exc}") from None

    def _parse_model(self, extra: dict[str, np.ndarray], table: QTable) -> None:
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
        if (terminal < 0).any():
            raise ValueError("a terminal count is below 0")
        n = self.num_actions
        rows = [
            table.index(tuple(s)) * n + int(a)
            for s, a in zip(states.tolist(), actions.tolist(), strict=True)
        ]
        if len(set(rows)) != m:
            raise ValueError("a state-action pair appears twice")
        model = _empty_model(max(m, 64), max(t, 64))
        model.pair_row[:m] = rows
        outcomes = 0
        seen: set[tuple[int, int]] = set()
        for p, s, c in zip(owner.tolist(), next_states.tolist(), next_counts.tolist(), strict=True):
            nxt = table.index(tuple(s))
            if (p, nxt) in seen:
                raise ValueError("a next state appears twice for one pair")
            seen.add((p, nxt))
            outcomes = _record(model, p, 0.0, nxt, outcomes)
            model.next_count[outcomes - 1] = c
        if (terminal + np.bincount(owner, weights=next_counts, minlength=m) != counts).any():
            raise ValueError("outcome counts do not add up to the visit count")
        model.visits[:m] = counts
        model.reward_sum[:m] = rewards
        model.terminal[:m] = terminal
        self._model, self._outcomes = model, outcomes
        self._pair_of = {row: p for p, row in enumerate(rows)}
