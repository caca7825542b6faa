"""The model-based agent: learn a model of the domain, plan on it, act (TEXPLORE and R-MAX).

This is the sequential agent: each step trains the model, re-plans if the model changed and
then returns the planner's action. The threaded real-time architecture (acting, model
learning and planning in parallel) builds on it in ``rl_agent.realtime``.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rl_agent.agents.files import read_archive, write_archive
from rl_agent.models.exploration import MODES, ExplorationModel
from rl_agent.models.factored import FactoredModel
from rl_agent.models.forest import Combination
from rl_agent.models.model import Change, Model
from rl_agent.models.rmax import RMaxModel
from rl_agent.planners.base import Planner, make_discretizer
from rl_agent.planners.mbs import MBS
from rl_agent.planners.policy_iteration import PolicyIteration
from rl_agent.planners.sweeping import PrioritizedSweeping
from rl_agent.planners.uct import UCT
from rl_agent.planners.value_iteration import ValueIteration
from rl_agent.realtime import RealTimePlanner, RealTimeStats
from rl_common import Agent, EnvDescription, Experience
from rl_common.seeding import SeedLike, make_rng, spawn_rngs

#: The release's model names -> (our learner, or "rmax").
MODEL_NAMES = {
    "tabular": "rmax", "rmax": "rmax",
    "tree": "c45", "texplore": "c45", "c45tree": "c45",
    "m5tree": "m5", "stump": "stump", "linearsplits": "linear_splits",
}
#: The release's planner names -> our planner.
PLANNER_NAMES = {
    "vi": "vi", "valueiteration": "vi",
    "pi": "pi", "policyiteration": "pi",
    "sweeping": "sweeping", "prioritizedsweeping": "sweeping",
    "uct": "uct", "delayeduct": "delayeduct",
    "paralleluct": "paralleluct", "realtimeuct": "paralleluct",
    "delayedparalleluct": "delayedparalleluct",
    "mbs": "mbs",
}

#: Planners that are UCT (the parallel ones run it in a thread).
UCT_KINDS = ("uct", "delayeduct", "paralleluct", "delayedparalleluct")

#: The ``format`` of a saved model-based agent's header, and its version.
FORMAT = "texplore-modelbased"
VERSION = 1


def _parse_log(
    where: str, arrays: dict[str, np.ndarray], num_actions: int, num_features: int
) -> tuple[list[Experience], list[tuple[int, ...]]]:
    """Check the experience arrays of a saved agent and return its experiences and histories."""

    def bad(reason: str) -> ValueError:
        return ValueError(f"malformed model-based agent file {where!r}: {reason}")

    states, next_states = arrays["states"], arrays["next_states"]
    actions, rewards = arrays["actions"], arrays["rewards"]
    terminals, histories = arrays["terminals"], arrays["histories"]
    count = actions.shape[0] if actions.ndim == 1 else -1
    if count < 0 or any(
        a.shape[0] != count for a in (states, next_states, rewards, terminals, histories)
    ):
        raise bad("the experience arrays must have one row per experience")
    if states.shape[1:] != (num_features,) or next_states.shape[1:] != (num_features,):
        raise bad(f"states and next_states must have shape (n, {num_features})")
    if states.dtype.kind != "f" or next_states.dtype.kind != "f" or rewards.dtype.kind != "f":
        raise bad("states, next_states and rewards must be float arrays")
    if actions.dtype.kind not in "iu" or histories.dtype.kind not in "iu" or histories.ndim != 2:
        raise bad("actions and histories must be integer arrays")
    if terminals.dtype != bool or rewards.ndim != 1 or terminals.ndim != 1:
        raise bad("rewards must be floats and terminals booleans, one per experience")
    if not all(np.isfinite(a).all() for a in (states, next_states, rewards)):
        raise bad("states, next_states and rewards must be finite")
    if ((actions < 0) | (actions >= num_actions)).any():
        raise bad(f"an action is outside 0..{num_actions - 1}")
    if ((histories < -1) | (histories >= num_actions)).any():
        raise bad(f"a history action is outside 0..{num_actions - 1} (or -1 for none)")
    experiences = [
        Experience(s, int(a), float(r), ns, bool(t))
        for s, a, r, ns, t in zip(states, actions, rewards, next_states, terminals, strict=True)
    ]
    return experiences, [tuple(int(a) for a in h if a >= 0) for h in histories]


def _choice(table: dict[str, str], value: str, what: str) -> str:
    try:
        return table[value.lower()]
    except KeyError:
        valid = ", ".join(sorted(table))
        raise ValueError(f"unknown {what} {value!r}; valid: {valid}") from None


class ModelBasedAgent(Agent):
    """Learns a model from experience and acts by planning on it.

    Args:
        description: the environment's description.
        model: ``c45tree`` (alias ``tree``, ``texplore``), ``m5tree``, ``stump``,
            ``linearsplits`` (factored forests) or ``tabular`` (alias ``rmax``: R-MAX counts).
        planner: ``paralleluct`` (the default, the release's; alias ``realtimeuct``: UCT
            and model learning in threads beside the acting thread,
            :mod:`rl_agent.realtime`), ``uct`` (the same search in the acting thread: each
            step trains, then plans), ``delayeduct`` (UCT whose search nodes are the state
            plus the history), ``delayedparalleluct``, ``vi``/``valueiteration``,
            ``pi``/``policyiteration``,
            ``sweeping``/``prioritizedsweeping``, or ``mbs`` (model-based simulation of a
            known action delay of ``history`` steps, planning with value iteration).
        explore: exploration, one of :data:`rl_agent.models.exploration.MODES`.
        combo: how forests combine their trees: average, best, weighted, separate.
        nmodels: trees per forest.
        reltrans: predict feature changes (relative transitions) instead of next values.
        history: number of past actions in the model's inputs (delays), and in the
            search nodes of ``delayeduct``; with ``mbs``, the known delay k instead (the
            model then takes no history).
        nstates: bins per feature for planning on continuous states (0: plan on exact
            states). The tabular (R-MAX) model then counts the grid points that represent
            the states (the planner asks it about grid points), not the exact states.
        bins: bins for each feature, comma-separated (``"12,120,4,10"``), instead of one
            ``nstates`` for all.
        m: known threshold (R-MAX; single trees' confidence).
        v: variance bonus weight (``variancenovelty``).
        n: novelty / unvisited bonus weight.
        gamma: discount factor.
        lambda_: UCT's eligibility-trace parameter (option name ``lambda``).
        epsilon: exploration rate of ``epsilongreedy``.
        actrate: actions per second: planning time per action is 1 / actrate.
        rollouts: UCT rollouts per action instead of the wall-clock budget (0: use the
            clock). A fixed count makes runs reproducible and faster than real time
            (with ``paralleluct``: each action waits for that many rollouts from its state;
            the model thread first trains on every experience so far, then the planning
            thread runs exactly that many rollouts: the same actions as ``uct`` for the
            same seed, whatever the machine's load).
        immediate: ``paralleluct`` only: return each action at once with the best found so
            far (planning goes on between states) instead of 1 / actrate after the step
            began (the release's behaviour).
        nice: parallel planners on Linux, in the wall-clock modes (``rollouts`` 0): added
            to the planning thread's niceness (0 to 19, capped at 19; 0: none), so that the
            acting thread, the middleware and the environment preempt it at once when
            they wake (the planning thread keeps a core busy between states). The
            model-learning thread keeps the process's priority: it holds the GIL for most
            of its work, and a descheduled holder would delay the acting thread.
        maxnodes: UCT's cap on the rows of its node table and of its prediction table; a
            full table drops its least recently used half (0: as many as 32 MiB of
            tables hold, 32768 for the car's 4 features and 7 actions).
        max_experiences: the memory cap: learn from this many experiences (seeds
            included), then no more (0: no cap). What grows with the experiences is the
            model's training data and the log :meth:`save` writes (docs/agents.md gives
            measured sizes); once the cap is reached the agent acts and plans on the
            model it has (:attr:`learning` is False).
        seed: seed of the agent's random stream; the model learner, the planner and the
            acting thread's exploration each draw from their own child stream
            (:func:`rl_common.seeding.spawn_rngs`; a :meth:`load` spawns new ones).

    Raises:
        ValueError: for unknown names or incompatible options (R-MAX with a history but
            not ``mbs``, a history with a planner other than the UCTs or MBS, MBS without
            one).
    """

    def __init__(
        self,
        description: EnvDescription,
        *,
        model: str = "c45tree",
        planner: str = "paralleluct",
        explore: str = "greedy",
        combo: str = "best",
        nmodels: int = 1,
        reltrans: bool = True,
        history: int = 0,
        nstates: int = 0,
        bins: str = "",
        m: int = 5,
        v: float = 0.0,
        n: float = 0.0,
        gamma: float = 0.99,
        lambda_: float = 0.1,
        epsilon: float = 0.1,
        actrate: float = 10.0,
        rollouts: int = 0,
        maxnodes: int = 0,
        immediate: bool = False,
        nice: int = 10,
        max_experiences: int = 0,
        seed: SeedLike = None,
    ) -> None:
        learner = _choice(MODEL_NAMES, model, "model")
        planner_kind = _choice(PLANNER_NAMES, planner, "planner")
        if explore not in MODES:
            raise ValueError(f"unknown explore {explore!r}; valid: {', '.join(MODES)}")
        if combo.lower() not in {c.value for c in Combination}:
            valid = ", ".join(c.value for c in Combination)
            raise ValueError(f"unknown combo {combo!r}; valid: {valid}")
        if not actrate > 0:  # also NaN
            raise ValueError(f"actrate must be > 0, got {actrate}")
        if not 0 < gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        if not 0 <= epsilon <= 1:
            raise ValueError(f"epsilon must be in [0, 1], got {epsilon}")
        if not 0 <= lambda_ <= 1:
            raise ValueError(f"lambda must be in [0, 1], got {lambda_}")
        if min(history, nstates, rollouts, maxnodes, max_experiences) < 0 or nmodels < 1:
            raise ValueError("history, nstates, rollouts, maxnodes and max_experiences must "
                             "be >= 0 and nmodels >= 1")
        if not 0 <= nice <= 19:
            raise ValueError(f"nice must be in [0, 19], got {nice}")
        if planner_kind == "mbs" and not history:
            raise ValueError("the mbs planner needs the known delay as history (>= 1)")
        if learner == "rmax" and history and planner_kind != "mbs":
            raise ValueError("the tabular (R-MAX) model does not take a history: use a tree")
        if history and planner_kind not in UCT_KINDS + ("mbs",):
            raise ValueError("a history (delayed domains) needs a uct planner or mbs")
        self.description = description
        self.options: dict[str, Any] = {
            "model": model, "planner": planner, "explore": explore, "combo": combo,
            "nmodels": nmodels, "reltrans": reltrans, "history": history, "nstates": nstates,
            "bins": bins, "m": m, "v": v, "n": n, "gamma": gamma, "lambda": lambda_,
            "epsilon": epsilon, "actrate": actrate, "rollouts": rollouts, "maxnodes": maxnodes,
            "immediate": immediate, "nice": nice, "max_experiences": max_experiences,
            "seed": seed if isinstance(seed, int) else None,
        }
        self._learner = learner
        self._planner_kind = planner_kind
        #: the parent stream: only spawns children, draws nothing itself.
        self.seed_stream = make_rng(seed)
        #: the acting thread's stream (epsilon-greedy exploration).
        self.rng = spawn_rngs(self.seed_stream, 1)[0]
        self.num_actions = description.num_actions
        self.explore = explore
        self.epsilon = epsilon
        #: past actions in the model's inputs (0 with MBS, whose delay is k).
        self.history_length = 0 if planner_kind == "mbs" else history
        #: The grid R-MAX counts on (None: exact states, or a tree model).
        self._rmax_grid = (
            make_discretizer(description.min_state, description.max_state, nstates, bins)
            if learner == "rmax"
            else None
        )
        self.model: Model
        self.planner: Planner
        self.model, self.planner = self._build()
        self._realtime = self._start_threads()
        self._log: list[tuple[Experience, tuple[int, ...]]] = []
        self._restart()

    def _build(self) -> tuple[Model, Planner]:
        """Return a new, untrained model and a planner on it, as the options ask.

        Each draws from a new child stream of :attr:`seed_stream`.
        """
        o, d = self.options, self.description
        model_rng, planner_rng = spawn_rngs(self.seed_stream, 2)
        base: Model
        if self._learner == "rmax":
            base = RMaxModel(d.num_actions, n_features=d.num_states, m=o["m"])
        else:
            base = FactoredModel(
                d,
                learner=self._learner,
                n_trees=o["nmodels"],
                combination=Combination(o["combo"].lower()),
                relative=o["reltrans"],
                history=self.history_length,
                m=o["m"],
                seed=model_rng,
            )
        gamma = o["gamma"]
        model: Model = base
        if self.explore not in ("greedy", "epsilongreedy"):
            qmax = d.max_reward / (1.0 - gamma) if gamma < 1 else d.max_reward
            model = ExplorationModel(
                base,
                self.explore,
                min_state=d.min_state,
                max_state=d.max_state,
                qmax=qmax,
                n=o["n"],
                v=o["v"],
            )
        discretizer = make_discretizer(d.min_state, d.max_state, o["nstates"], o["bins"])
        planner: Planner
        if self._planner_kind in UCT_KINDS:
            planner = UCT(
                d.num_actions,
                gamma=gamma,
                lambda_=o["lambda"],
                reward_range=d.reward_range,
                max_rollouts=o["rollouts"] or 500000,
                max_time=None if o["rollouts"] else 1.0 / o["actrate"],
                discretizer=discretizer,
                history=self.history_length,
                delayed=self._planner_kind.startswith("delayed"),
                max_nodes=o["maxnodes"],
                seed=planner_rng,
            )
        else:
            kind = "vi" if self._planner_kind == "mbs" else self._planner_kind
            cls = {"vi": ValueIteration, "pi": PolicyIteration, "sweeping": PrioritizedSweeping}
            planner = cls[kind](d.num_actions, gamma=gamma, discretizer=discretizer,
                                   seed=planner_rng)
            if self._planner_kind == "mbs":
                planner = MBS(planner, o["history"])
        planner.set_model(model)
        return model, planner

    def _start_threads(self) -> RealTimePlanner | None:
        """Start the model-learning and planning threads of the parallel planners.

        They stop when :meth:`close` is called, and at the latest when this agent is
        garbage-collected (the threads hold the planner, not the agent).
        """
        if not self._planner_kind.endswith("paralleluct"):
            return None
        o = self.options
        realtime = RealTimePlanner(self.model, self.planner, period=1.0 / o["actrate"],
                                   wait=not o["immediate"], rollouts=o["rollouts"],
                                   histories=self.history_length > 0,
                                   nice=0 if o["rollouts"] else o["nice"])
        #: closes the threads once: at close(), or when this agent is collected
        self._close_threads = weakref.finalize(self, realtime.close)
        return realtime

    def _restart(self) -> None:
        """Forget the current episode."""
        self._history: list[int] = []
        self._prev_state: np.ndarray | None = None
        self._prev_action = 0
        self._prev_history: tuple[int, ...] = ()

    def _act(self, state: np.ndarray, started: float) -> int:
        if self.explore == "epsilongreedy" and self.rng.random() < self.epsilon:
            action = int(self.rng.integers(self.num_actions))
        elif self._realtime is not None:
            action = self._realtime.act(state, tuple(self._history), started)
        else:
            action = int(self.planner.best_action(state, tuple(self._history)))
        self._prev_state = np.asarray(state, dtype=np.float64).copy()
        self._prev_action = action
        self._prev_history = tuple(self._history)
        if self.history_length:
            self._history = (self._history + [action])[-self.history_length :]
        return action

    def _learn(self, reward: float, next_state: np.ndarray, terminal: bool) -> None:
        experience = Experience(self._prev_state, self._prev_action, reward, next_state, terminal)
        if isinstance(self.planner, MBS):
            effective = self.planner.effective(experience)
            if effective is None:
                return
            experience = effective
        self._train([experience], [self._prev_history])

    def _train(
        self, experiences: Sequence[Experience], histories: Sequence[tuple[int, ...]]
    ) -> None:
        """Train the model, show the planner the experiences, re-plan if the model changed.

        With a parallel planner the experiences go to the model thread's queue instead.
        R-MAX on a grid learns the experiences between the grid points of their states
        (the log keeps the exact ones). Beyond ``max_experiences`` nothing is learnt.
        """
        cap = self.options["max_experiences"]
        if cap:
            room = max(0, cap - len(self._log))
            experiences, histories = experiences[:room], histories[:room]
            if not experiences:
                return
        self._log.extend(zip(experiences, histories, strict=True))
        grid = self._rmax_grid
        if grid is not None:
            experiences = [
                Experience(grid.snap(e.state), e.action, e.reward, grid.snap(e.next_state),
                           e.terminal)
                for e in experiences
            ]
        if self._realtime is not None:
            self._realtime.submit(experiences, histories)
            return
        if self.history_length:
            changed = self.model.update(experiences, histories)
        else:
            changed = self.model.update(experiences)
        for experience in experiences:
            self.planner.observe(experience)
        if changed & Change.OUTCOMES:  # a confidence alone is read by no planner
            self.planner.plan_on_new_model()

    def first_action(self, state: np.ndarray) -> int:
        """Start an episode (history zeroed) and return the planned action."""
        started = time.perf_counter()
        self._history = []
        self.planner.set_first()
        return self._act(state, started)

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Learn from the last step, re-plan if the model changed, return the next action."""
        started = time.perf_counter()
        self._learn(reward, state, False)
        return self._act(state, started)

    def last_action(self, reward: float) -> None:
        """Learn from the step that ended the episode."""
        self._learn(reward, self._prev_state, True)

    @property
    def realtime_stats(self) -> RealTimeStats | None:
        """The background threads' figures so far (None without a parallel planner)."""
        return None if self._realtime is None else self._realtime.stats

    @property
    def learnt_count(self) -> int:
        """How many experiences the model was trained on (seeds included)."""
        return len(self._log)

    def learnt_since(self, start: int) -> list[tuple[Experience, tuple[int, ...]]]:
        """Return ``(experience, history before it)`` of what was learnt after ``start``.

        These are what :meth:`replay` takes back: with ``planner=mbs`` (a known delay) an
        experience carries the action that took effect, not the one sent, and the first
        ``delay`` steps of an episode teach nothing; a log of the steps as they came would
        be replayed with the wrong actions.
        """
        return self._log[start:]

    @property
    def learning(self) -> bool:
        """False once ``max_experiences`` experiences were learnt from."""
        cap = self.options["max_experiences"]
        return not cap or len(self._log) < cap

    def seed_with(self, experiences: Sequence[Experience]) -> None:
        """Train the model on the environment's seed experiences and re-plan."""
        self.replay(experiences, [()] * len(experiences))

    def replay(
        self, experiences: Sequence[Experience], histories: Sequence[Sequence[int]]
    ) -> None:
        """Train the model on logged experiences, each with the history before it."""
        if experiences:
            k = self.history_length
            self._train(list(experiences),
                        [tuple(int(a) for a in h)[-k:] if k else () for h in histories])

    def save(self, path: str | Path) -> None:
        """Write every experience the model was trained on, and the options, to ``path``.

        The npz archive of :mod:`rl_agent.agents.files` (header format :data:`FORMAT`) with
        the arrays ``states``, ``actions``, ``rewards``, ``next_states``, ``terminals`` and
        ``histories`` (-1 where a history is shorter); docs/agents.md has the layout.
        """
        d = self.description
        experiences = [e for e, _ in self._log]
        k = self.history_length
        histories = np.full((len(self._log), k), -1, dtype=np.int64)
        for row, (_, h) in zip(histories, self._log, strict=True):
            if h:
                row[k - len(h) :] = h
        header = {
            "format": FORMAT,
            "version": VERSION,
            "agent": "modelbased",
            "num_actions": d.num_actions,
            "num_features": d.num_states,
            "history": k,
            "options": self.options,
        }
        write_archive(
            path,
            header,
            {
                "states": np.array([e.state for e in experiences]).reshape(-1, d.num_states),
                "actions": np.array([e.action for e in experiences], dtype=np.int64),
                "rewards": np.array([e.reward for e in experiences], dtype=np.float64),
                "next_states": np.array([e.next_state for e in experiences]).reshape(
                    -1, d.num_states
                ),
                "terminals": np.array([e.terminal for e in experiences], dtype=bool),
                "histories": histories,
            },
        )

    def load(self, path: str | Path) -> None:
        """Replace the model by one trained on the experiences saved at ``path``; re-plan.

        The new model and planner draw from new child streams of this agent's seed, so two
        agents with the same options and seed that load the same file act the same, bit for bit
        (the saving agent's own trees, grown one experience at a time, may differ). The
        episode restarts.

        Raises:
            FileNotFoundError: if there is no file at ``path``.
            ValueError: if the file is malformed, or its actions, features or history
                length differ from this agent's.
        """
        d = self.description
        where = str(path)
        header, arrays = read_archive(
            path,
            kind="model-based agent",
            fmt=FORMAT,
            version=VERSION,
            required=("states", "actions", "rewards", "next_states", "terminals", "histories"),
            num_actions=d.num_actions,
            num_features=d.num_states,
        )
        if header.get("history") != self.history_length:
            raise ValueError(
                f"{where!r} holds a history of {header.get('history')!r} actions, "
                f"this agent uses {self.history_length}"
            )
        experiences, histories = _parse_log(where, arrays, d.num_actions, d.num_states)
        self.close()
        self.model, self.planner = self._build()
        self._realtime = self._start_threads()
        self._log = []
        self._restart()
        if experiences:
            self._train(experiences, histories)

    def close(self) -> None:
        """Stop and join the parallel planner's threads (if any)."""
        if self._realtime is not None:
            self._close_threads()
            self._realtime = None
