"""The model-based agent: learn a model of the domain, plan on it, act (TEXPLORE and R-MAX).

This is the sequential agent: each step trains the model, re-plans if the model changed and
then returns the planner's action. The threaded real-time architecture (acting, model
learning and planning in parallel) builds on it in ``rl_agent.realtime``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rl_agent.models.exploration import MODES, ExplorationModel
from rl_agent.models.factored import FactoredModel
from rl_agent.models.forest import Combination
from rl_agent.models.model import Model
from rl_agent.models.rmax import RMaxModel
from rl_agent.planners.base import Planner, make_discretizer
from rl_agent.planners.policy_iteration import PolicyIteration
from rl_agent.planners.sweeping import PrioritizedSweeping
from rl_agent.planners.uct import UCT
from rl_agent.planners.value_iteration import ValueIteration
from rl_common import Agent, EnvDescription, Experience
from rl_common.seeding import SeedLike, make_rng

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
    "uct": "uct",
}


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
        planner: ``uct``, ``vi``/``valueiteration``, ``pi``/``policyiteration``,
            ``sweeping``/``prioritizedsweeping``.
        explore: exploration, one of :data:`rl_agent.models.exploration.MODES`.
        combo: how forests combine their trees: average, best, weighted, separate.
        nmodels: trees per forest.
        reltrans: predict feature changes (relative transitions) instead of next values.
        history: number of past actions in the model's inputs and UCT's nodes (delays).
        nstates: bins per feature for planning on continuous states (0: plan on exact
            states).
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
            clock). A fixed count makes runs reproducible and faster than real time.
        seed: seed of the agent's random stream (model, planner, exploration).

    Raises:
        ValueError: for unknown names or incompatible options (R-MAX with relative
            transitions or a history, a history with a planner other than UCT).
    """

    def __init__(
        self,
        description: EnvDescription,
        *,
        model: str = "c45tree",
        planner: str = "uct",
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
        seed: SeedLike = None,
    ) -> None:
        learner = _choice(MODEL_NAMES, model, "model")
        planner_kind = _choice(PLANNER_NAMES, planner, "planner")
        if explore not in MODES:
            raise ValueError(f"unknown explore {explore!r}; valid: {', '.join(MODES)}")
        if actrate <= 0:
            raise ValueError(f"actrate must be > 0, got {actrate}")
        if not 0 < gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        if history < 0 or nstates < 0 or rollouts < 0 or nmodels < 1:
            raise ValueError("history, nstates and rollouts must be >= 0 and nmodels >= 1")
        if learner == "rmax" and history:
            raise ValueError("the tabular (R-MAX) model does not take a history: use a tree")
        if history and planner_kind != "uct":
            raise ValueError("a history (delayed domains) needs the uct planner")
        if history and explore not in ("greedy", "epsilongreedy"):
            raise ValueError(f"explore {explore!r} does not take a history yet: use greedy")
        self.description = description
        self.rng = make_rng(seed)
        self.num_actions = description.num_actions
        self.explore = explore
        self.epsilon = epsilon
        self.history_length = history
        base: Model
        if learner == "rmax":
            base = RMaxModel(description.num_actions, n_features=description.num_states, m=m)
        else:
            base = FactoredModel(
                description,
                learner=learner,
                n_trees=nmodels,
                combination=Combination(combo),
                relative=reltrans,
                history=history,
                m=m,
                seed=self.rng,
            )
        qmax = description.max_reward / (1.0 - gamma) if gamma < 1 else description.max_reward
        if explore in ("greedy", "epsilongreedy"):
            self.model: Model = base
        else:
            self.model = ExplorationModel(
                base,
                explore,
                min_state=description.min_state,
                max_state=description.max_state,
                qmax=qmax,
                n=n,
                v=v,
            )
        discretizer = make_discretizer(
            description.min_state, description.max_state, nstates, bins
        )
        budget = None if rollouts else 1.0 / actrate
        self.planner: Planner
        if planner_kind == "uct":
            self.planner = UCT(
                description.num_actions,
                gamma=gamma,
                lambda_=lambda_,
                reward_range=description.reward_range,
                max_rollouts=rollouts or 500000,
                max_time=budget,
                discretizer=discretizer,
                history=history,
                seed=self.rng,
            )
        else:
            cls = {"vi": ValueIteration, "pi": PolicyIteration, "sweeping": PrioritizedSweeping}[
                planner_kind
            ]
            self.planner = cls(
                description.num_actions, gamma=gamma, discretizer=discretizer, seed=self.rng
            )
        self.planner.set_model(self.model)
        self._history: list[int] = []
        self._prev_state: np.ndarray | None = None
        self._prev_action = 0
        self._prev_history: tuple[int, ...] = ()

    def _act(self, state: np.ndarray) -> int:
        if self.explore == "epsilongreedy" and self.rng.random() < self.epsilon:
            action = int(self.rng.integers(self.num_actions))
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
        if isinstance(self.model, FactoredModel):
            changed = self.model.update([experience], [self._prev_history])
        else:
            changed = self.model.update([experience])
        self.planner.observe(experience)
        if changed:
            self.planner.plan_on_new_model()

    def first_action(self, state: np.ndarray) -> int:
        """Start an episode (history zeroed) and return the planned action."""
        self._history = []
        self.planner.set_first()
        return self._act(state)

    def next_action(self, reward: float, state: np.ndarray) -> int:
        """Learn from the last step, re-plan if the model changed, return the next action."""
        self._learn(reward, state, False)
        return self._act(state)

    def last_action(self, reward: float) -> None:
        """Learn from the step that ended the episode."""
        self._learn(reward, self._prev_state, True)

    def seed_with(self, experiences: Sequence[Experience]) -> None:
        """Train the model on the environment's seed experiences and re-plan."""
        if not experiences:
            return
        changed = self.model.update(list(experiences))
        for experience in experiences:
            self.planner.observe(experience)
        if changed:
            self.planner.plan_on_new_model()
