"""Tabular action values shared by the Q-learning, Sarsa, Dyna and saved-policy agents.

A :class:`QTable` maps each exact state (the tuple of its float features) to a row of
``num_actions`` action values, created at the initial value on first sight.

Q-table files are ``.npz`` archives read with ``allow_pickle=False``. Layout:

``header``
    0-d unicode array holding a JSON object: ``format`` (``"texplore-qtable"``),
    ``version`` (1), ``agent`` (the saving agent's name), ``num_actions``,
    ``num_features`` and ``options`` (the agent's scalar options).
``states``
    float64 array of shape ``(num_states, num_features)``, one distinct state per row.
``q``
    float64 array of shape ``(num_states, num_actions)``, the action values of each row
    of ``states``.

An agent may add arrays of its own (named ``extra_<name>``, for example Dyna's model).
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numba
import numpy as np

from rl_agent.agents.files import read_archive, write_archive
from rl_common import Agent, EnvDescription, Experience
from rl_common.experience import as_state, check_num_actions
from rl_common.interfaces import check_action
from rl_common.seeding import SeedLike, make_rng

FORMAT = "texplore-qtable"
VERSION = 1
_EXTRA = "extra_"

StateKey = tuple[float, ...]


def state_key(state: object) -> StateKey:
    """Return the exact, hashable key of a state vector.

    Raises:
        ValueError: if ``state`` is not a flat sequence of finite numbers.
    """
    return tuple(as_state(state).tolist())


def argmax_random(values: np.ndarray, rng: np.random.Generator) -> int:
    """Return the index of a maximum of ``values``, ties broken uniformly at random.

    The generator is drawn from only when there is a tie.
    """
    ties = np.flatnonzero(values == values.max())
    if ties.size == 1:
        return int(ties[0])
    return int(ties[rng.integers(ties.size)])


@numba.njit(cache=True, nogil=True)
def epsilon_greedy(q, s, epsilon, u):
    """Return an epsilon-greedy action of row ``s`` from one uniform draw ``u`` in [0, 1).

    ``u < epsilon`` picks the action ``floor(u / epsilon * num_actions)`` (uniform);
    otherwise ``(u - epsilon) / (1 - epsilon)``, uniform too, picks among the maxima.
    """
    num_actions = q.shape[1]
    if u < epsilon:
        return min(int(u / epsilon * num_actions), num_actions - 1)
    best = q[s].max()
    ties = 0
    for a in range(num_actions):
        if q[s, a] == best:
            ties += 1
    pick = min(int((u - epsilon) / (1.0 - epsilon) * ties), ties - 1)
    for a in range(num_actions):
        if q[s, a] == best:
            if pick == 0:
                return a
            pick -= 1
    return num_actions - 1


@numba.njit(cache=True, nogil=True)
def q_update(q, s, a, reward, nxt, alpha, gamma):
    """Move ``Q(s, a)`` a step ``alpha`` toward ``reward + gamma * max Q(nxt)``.

    ``nxt`` < 0 is the end of the episode: the target is ``reward``.
    """
    target = reward
    if nxt >= 0:
        target += gamma * q[nxt].max()
    q[s, a] += alpha * (target - q[s, a])


@numba.njit(cache=True, nogil=True)
def q_step(q, s, a, reward, nxt, alpha, gamma, epsilon, u):
    """Apply :func:`q_update` to ``(s, a)``, then return :func:`epsilon_greedy` in ``nxt``."""
    q_update(q, s, a, reward, nxt, alpha, gamma)
    return epsilon_greedy(q, nxt, epsilon, u)


class Uniforms:
    """Uniform draws in [0, 1) from a generator, taken from it 256 at a time.

    One ``Generator.random()`` call costs about as much as a whole Q-learning step; a draw
    from the block costs a list pop.
    """

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._block: list[float] = []

    def draw(self) -> float:
        """Return the next uniform draw."""
        if not self._block:
            self._block = self.rng.random(256).tolist()[::-1]
        return self._block.pop()


class QTable:
    """Action values by exact state, each new state starting at ``initial_value``.

    The values live in one array, a row per state in the order the states were added
    (:attr:`values`); the array is replaced by a larger one as states are added, so rows
    and views of it are valid until the next state is added.

    Raises:
        ValueError: if ``num_actions`` is outside ``[1, MAX_ACTIONS]`` (the rows are
            allocated per action) or ``initial_value`` is not finite.
    """

    def __init__(self, num_actions: int, initial_value: float = 0.0) -> None:
        if not np.isfinite(initial_value):
            raise ValueError(f"initialvalue must be finite, got {initial_value}")
        self.num_actions = check_num_actions(num_actions)
        self.initial_value = float(initial_value)
        #: row of each state.
        self.ids: dict[StateKey, int] = {}
        #: the state of each row.
        self.keys: list[StateKey] = []
        self._values = np.empty((64, self.num_actions))

    def __len__(self) -> int:
        return len(self.keys)

    def __iter__(self) -> Iterator[StateKey]:
        return iter(self.keys)

    @property
    def values(self) -> np.ndarray:
        """The value array: row ``index(key)`` holds ``key``'s values (rows beyond are unused)."""
        return self._values

    def index(self, key: StateKey) -> int:
        """Return the row of ``key``, adding the state (at the initial value) if new."""
        sid = self.ids.get(key)
        if sid is None:
            sid = len(self.keys)
            if sid == self._values.shape[0]:
                grown = np.empty((2 * sid, self.num_actions))
                grown[:sid] = self._values
                self._values = grown
            self._values[sid] = self.initial_value
            self.ids[key] = sid
            self.keys.append(key)
        return sid

    def row(self, key: StateKey) -> np.ndarray:
        """Return the (mutable) action values of ``key``, adding the state if new."""
        sid = self.index(key)  # first: adding a state may replace the array
        return self._values[sid]

    def peek(self, key: StateKey) -> np.ndarray | None:
        """Return the action values of ``key`` without adding it, or None if unseen."""
        sid = self.ids.get(key)
        return None if sid is None else self._values[sid]

    def to_arrays(self, num_features: int) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(states, q)`` arrays in insertion order (see the module docstring)."""
        states = np.array(self.keys, dtype=np.float64).reshape(-1, num_features)
        return states, self._values[: len(self.keys)].copy()

    @classmethod
    def from_arrays(cls, states: np.ndarray, q: np.ndarray, initial_value: float) -> QTable:
        """Return a table holding row ``q[i]`` for state ``states[i]``."""
        table = cls(q.shape[1], initial_value)
        for state, values in zip(states, q, strict=True):
            sid = table.index(tuple(state.tolist()))  # first: it may replace the array
            table._values[sid] = values
        return table


def save_qtable(
    path: str | Path,
    table: QTable,
    *,
    agent: str,
    num_features: int,
    options: Mapping[str, Any],
    extra: Mapping[str, np.ndarray] | None = None,
) -> None:
    """Write ``table`` to ``path`` in the layout of the module docstring (no pickle)."""
    header = {
        "format": FORMAT,
        "version": VERSION,
        "agent": agent,
        "num_actions": table.num_actions,
        "num_features": int(num_features),
        "options": dict(options),
    }
    states, q = table.to_arrays(num_features)
    arrays = {_EXTRA + name: value for name, value in (extra or {}).items()}
    write_archive(path, header, {"states": states, "q": q, **arrays})


def load_qtable(
    path: str | Path, *, num_actions: int | None = None, num_features: int | None = None
) -> tuple[QTable, dict[str, Any], dict[str, np.ndarray]]:
    """Read a Q-table file; return ``(table, header, extra arrays by name)``.

    Args:
        path: the file written by :func:`save_qtable`.
        num_actions: if given, the number of actions the file must have.
        num_features: if given, the number of state features the file must have.

    Raises:
        FileNotFoundError: if there is no file at ``path``.
        ValueError: if the file is not a valid Q-table file, or does not match
            ``num_actions`` or ``num_features``.
    """
    where = str(path)
    header, arrays = read_archive(
        path,
        kind="Q-table",
        fmt=FORMAT,
        version=VERSION,
        required=("states", "q"),
        num_actions=num_actions,
        num_features=num_features,
    )

    def bad(reason: str) -> ValueError:
        return ValueError(f"malformed Q-table file {where!r}: {reason}")

    n_act, n_feat = header["num_actions"], header["num_features"]
    states, q = arrays["states"], arrays["q"]
    if states.dtype.kind != "f" or q.dtype.kind != "f":
        raise bad("states and q must be float arrays")
    if states.ndim != 2 or states.shape[1] != n_feat:
        raise bad(f"states must have shape (n, {n_feat}), got {states.shape}")
    if q.shape != (states.shape[0], n_act):
        raise bad(f"q must have shape ({states.shape[0]}, {n_act}), got {q.shape}")
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(q))):
        raise bad("states and q must be finite")
    if len({tuple(s) for s in states.tolist()}) != states.shape[0]:
        raise bad("a state appears twice")
    initial = header.get("options", {}).get("initialvalue", 0.0)
    if not isinstance(initial, (int, float)) or isinstance(initial, bool):
        raise bad("options.initialvalue must be a number")
    table = QTable.from_arrays(states.astype(np.float64), q.astype(np.float64), initial)
    extra = {k[len(_EXTRA) :]: v for k, v in arrays.items() if k.startswith(_EXTRA)}
    return table, header, extra


class TabularQAgent(Agent):
    """Base of the tabular agents: a Q table, epsilon-greedy choice, npz save and load.

    Subclasses set :attr:`name` and implement :meth:`update`, the one-step update that
    :meth:`seed_with` applies to each experience.
    """

    #: the agent's registry name, written into saved files.
    name: ClassVar[str] = ""

    def __init__(
        self,
        description: EnvDescription,
        *,
        alpha: float,
        gamma: float,
        epsilon: float,
        initialvalue: float,
        seed: SeedLike,
    ) -> None:
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {alpha}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        if not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
        self.description = description
        self.num_actions = description.num_actions
        self.alpha = float(alpha)
        self.gamma = float(gamma)
        self.epsilon = float(epsilon)
        self.initialvalue = float(initialvalue)
        self.seed = seed
        self.rng = make_rng(seed)
        self.uniforms = Uniforms(self.rng)
        self.q = QTable(self.num_actions, self.initialvalue)
        #: the row and action of the last step (None between episodes).
        self._last: tuple[int, int] | None = None

    def options(self) -> dict[str, Any]:
        """Return the agent's options as JSON-ready scalars (a Generator seed as None)."""
        seed = self.seed if isinstance(self.seed, int) else None
        return {
            "alpha": self.alpha,
            "gamma": self.gamma,
            "epsilon": self.epsilon,
            "initialvalue": self.initialvalue,
            "seed": seed,
        }

    def state_index(self, state: object) -> int:
        """Return the Q-table row of ``state``, adding the state if new.

        A state already in the table is found by its values alone; a new one is checked
        first (the one check of a state per step).

        Raises:
            ValueError: if a new state is not a flat sequence of finite numbers, one per
                feature.
        """
        try:
            sid = self.q.ids.get(tuple(state.tolist()))  # type: ignore[attr-defined]
        except (AttributeError, TypeError):
            sid = None
        if sid is None:
            key = state_key(state)
            if len(key) != self.description.num_states:
                raise ValueError(
                    f"state must have {self.description.num_states} features, got {len(key)}"
                )
            sid = self.q.index(key)
        return sid

    def choose(self, sid: int) -> int:
        """Return an epsilon-greedy action in row ``sid``, ties broken at random.

        One uniform draw of the agent's stream decides both (see :func:`epsilon_greedy`).
        """
        return int(epsilon_greedy(self.q.values, sid, self.epsilon, self.uniforms.draw()))

    def experience_indices(self, experience: Experience) -> tuple[int, int, int]:
        """Return the experience's state row, action and next state row (-1 if terminal).

        Raises:
            ValueError: if a state is invalid or the action is out of range.
        """
        action = check_action(experience.action, self.num_actions)
        sid = self.state_index(experience.state)
        nxt = -1 if experience.terminal else self.state_index(experience.next_state)
        return sid, action, nxt

    def _previous(self) -> tuple[int, int]:
        """Return the row and action of the last step."""
        if self._last is None:
            raise RuntimeError("call first_action before next_action or last_action")
        return self._last

    @abstractmethod
    def update(self, experience: Experience) -> None:
        """Learn from one experience (its terminal flag selects the terminal target)."""

    def seed_with(self, experiences: Sequence[Experience]) -> None:
        """Learn from each experience in order; terminal ones use the target ``r``."""
        for experience in experiences:
            self.update(experience)

    def _extra(self) -> dict[str, np.ndarray]:
        """Return arrays saved beside the Q table (none by default)."""
        return {}

    def _load_extra(self, extra: dict[str, np.ndarray], where: str, table: QTable) -> None:
        """Restore what :meth:`_extra` saved (nothing by default) beside the loaded ``table``."""

    def save(self, path: str | Path) -> None:
        """Write the Q table (and any extra learned state) to ``path`` as npz."""
        save_qtable(
            path,
            self.q,
            agent=self.name,
            num_features=self.description.num_states,
            options=self.options(),
            extra=self._extra(),
        )

    def load(self, path: str | Path) -> None:
        """Replace the Q table with the one saved at ``path``; the episode restarts.

        Raises:
            FileNotFoundError: if there is no file at ``path``.
            ValueError: if the file is malformed or its sizes differ from the environment's.
        """
        table, _, extra = load_qtable(
            path, num_actions=self.num_actions, num_features=self.description.num_states
        )
        table.initial_value = self.initialvalue
        self._load_extra(extra, str(path), table)
        self.q = table
        self._restart()

    def _restart(self) -> None:
        """Forget the current episode (called after :meth:`load`)."""
        self._last = None
