"""The factored model: one forest per state feature, plus reward and termination forests.

Inputs of every forest: the state features, then the k-action history (one-hot per past
action, oldest first; all zeros before the first action of an episode), then a one-hot of
the action. Each feature's forest predicts its next value (relative transitions: the
change, added back at prediction) independently of the others.

The next-state distribution is the product of the per-feature distributions. Enumerating
that product blows up exponentially with the number of features, so branches whose
probability falls below ``min_prob`` are dropped as they are built (at most 1/min_prob
survive each feature) and the survivors are renormalised (docs/models.md).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence

import numba
import numpy as np

from rl_agent.models.buffer import InputStore
from rl_agent.models.c45 import C45Tree
from rl_agent.models.forest import Combination, Forest
from rl_agent.models.learner import TreeLearner
from rl_agent.models.linear_splits import LinearSplitsTree
from rl_agent.models.m5 import M5Tree
from rl_agent.models.model import Change, Model, Prediction, unknown_prediction
from rl_agent.models.packed import PackedModel, Packer, known_views, query_state, unpack
from rl_agent.models.stump import Stump
from rl_common import EnvDescription, Experience
from rl_common.seeding import SeedLike, make_rng

#: The release's tree threshold, as a fraction of each output's range.
TREE_RANGE_PCT = 0.0001
#: Probability that a forest skips each split candidate at each build.
FOREST_FEAT_PCT = 0.2
#: The history of a query without one.
_NO_HISTORY = np.zeros(0, dtype=np.int64)


def _learner_factory(
    learner: str, output_range: float, feat_pct: float, bounds: tuple[np.ndarray, np.ndarray],
    resolution: float,
) -> Callable:
    makers: dict[str, Callable[[int, np.random.Generator], TreeLearner]] = {
        "c45": lambda n, rng: C45Tree(
            n, feat_pct=feat_pct, seed=rng, resolution=resolution * output_range
        ),
        "stump": lambda n, rng: Stump(n, feat_pct=feat_pct, seed=rng),
        "m5": lambda n, rng: M5Tree(
            n, output_range=output_range, input_bounds=bounds, all_features=True,
            feat_pct=feat_pct, seed=rng,
        ),
        "m5subtree": lambda n, rng: M5Tree(
            n, output_range=output_range, input_bounds=bounds, all_features=False,
            feat_pct=feat_pct, seed=rng,
        ),
        "linear_splits": lambda n, rng: LinearSplitsTree(
            n, output_range=output_range, input_bounds=bounds, feat_pct=feat_pct, seed=rng
        ),
    }
    try:
        return makers[learner]
    except KeyError:
        raise ValueError(
            f"unknown learner {learner!r}; valid learners: {', '.join(sorted(makers))}"
        ) from None


#: Names accepted by ``FactoredModel(learner=...)``.
LEARNERS = ("c45", "linear_splits", "m5", "m5subtree", "stump")


class FactoredModel(Model):
    """TEXPLORE's model of the environment, learnt from experiences.

    Args:
        description: the environment's description (feature ranges, reward range, actions,
            episodic, stochastic).
        learner: tree kind, one of :data:`LEARNERS` (``c45`` for discrete domains, ``m5``
            for continuous ones).
        n_trees: trees per forest (1: a single tree; TEXPLORE uses 5).
        combination: how a forest combines its trees (see :class:`Combination`).
        relative: predict the change of each feature rather than its next value.
        history: number of past actions in the inputs (k, for delayed domains).
        m: known threshold (used by the confidence of single trees).
        min_prob: next-state branches less likely than this are dropped.
        resolution: C4.5 outputs within half this fraction of the output's range of an
            output seen before are its class (:class:`C45Tree`'s ``resolution``); 0, as
            the release: every distinct value is a class (docs/models.md measures both).
        seed: random stream of the forests.

    Attributes:
        generation: the number of updates that reported a change; :attr:`packed` carries
            the generation it was packed at.

    Raises:
        ValueError: for a negative history or resolution, or a ``min_prob`` outside (0, 1].
    """

    def __init__(
        self,
        description: EnvDescription,
        *,
        learner: str = "c45",
        n_trees: int = 5,
        combination: Combination | str = Combination.AVERAGE,
        relative: bool = True,
        history: int = 0,
        m: int = 5,
        min_prob: float = 1e-3,
        resolution: float = 0.0,
        seed: SeedLike = None,
    ) -> None:
        if history < 0:
            raise ValueError(f"history must be >= 0, got {history}")
        if not resolution >= 0:
            raise ValueError(f"resolution must be >= 0, got {resolution}")
        if not 0.0 < min_prob <= 1.0:
            raise ValueError(f"min_prob must be in (0, 1], got {min_prob}")
        self.description = description
        self.n_features = description.num_states
        self.num_actions = description.num_actions
        self.relative = relative
        self.history = history
        self.min_prob = min_prob
        self.rng = make_rng(seed)
        self.n_inputs = self.n_features + (history + 1) * self.num_actions
        feat_pct = FOREST_FEAT_PCT if n_trees > 1 else 0.0
        ranges = np.maximum(description.max_state - description.min_state, 1e-12)
        outputs = [*ranges, max(description.reward_range, 1e-12)]
        if description.episodic:
            outputs.append(1.0)
        one_hots = (history + 1) * self.num_actions
        bounds = (
            np.concatenate([description.min_state, np.zeros(one_hots)]),
            np.concatenate([description.max_state, np.ones(one_hots)]),
        )
        #: Every forest's input rows, stored once (the trees keep row numbers).
        self.store = InputStore(self.n_inputs)
        self.forests = []
        for out_range in outputs:
            make_tree = _learner_factory(learner, float(out_range), feat_pct, bounds, resolution)
            threshold = TREE_RANGE_PCT * out_range
            continuous = learner != "c45" and learner != "stump"
            self.forests.append(
                Forest(
                    make_tree,
                    self.n_inputs,
                    n_trees=n_trees,
                    combination=combination,
                    merge_threshold=threshold,
                    noise=0.2 * threshold if continuous and not description.stochastic else 0.0,
                    output_range=float(out_range),
                    m=m,
                    seed=self.rng,
                    store=self.store,
                )
            )
        self.feature_forests = self.forests[: self.n_features]
        self.reward_forest = self.forests[self.n_features]
        self.terminal_forest = self.forests[-1] if description.episodic else None
        self.n_experiences = 0
        self.generation = 0
        self._packer = Packer()
        self._packed: PackedModel | None = None

    def inputs(self, state: np.ndarray, action: int, history: Sequence[int] = ()) -> np.ndarray:
        """Return the forests' input vector for ``(state, history, action)``.

        ``history`` holds the last k actions, oldest first; fewer than k (the start of an
        episode) leave the missing oldest slots all zero.

        Raises:
            ValueError: for a wrong-length or non-finite state, an out-of-range action, or
                a history longer than k.
        """
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (self.n_features,) or not np.isfinite(state).all():
            raise ValueError(
                f"state must be {self.n_features} finite numbers, got {state.tolist()}"
            )
        if not 0 <= action < self.num_actions:
            raise ValueError(f"action {action} is out of range [0, {self.num_actions})")
        if len(history) > self.history:
            raise ValueError(f"history holds {len(history)} actions; k is {self.history}")
        x = np.zeros(self.n_inputs)
        x[: self.n_features] = state
        offset = self.n_features + (self.history - len(history)) * self.num_actions
        for past in history:
            if not 0 <= past < self.num_actions:
                raise ValueError(f"history action {past} is out of range")
            x[offset + past] = 1.0
            offset += self.num_actions
        x[self.n_features + self.history * self.num_actions + action] = 1.0
        return x

    def update(
        self,
        experiences: Sequence[Experience],
        histories: Sequence[Sequence[int]] | None = None,
    ) -> Change:
        """Train on ``experiences``; ``histories[i]`` is the history before experience i.

        Terminal transitions train only the reward and termination forests.

        Returns:
            What changed in any forest (see :meth:`Forest.add_batch`); a change increments
            :attr:`generation`.
        """
        if not experiences:
            return Change.NONE
        if histories is None:
            histories = [()] * len(experiences)
        X = np.array(  # noqa: N806
            [self.inputs(e.state, e.action, h) for e, h in zip(experiences, histories, strict=True)]
        )
        rewards = np.array([e.reward for e in experiences])
        terminal = np.array([e.terminal for e in experiences], dtype=bool)
        ids = self.store.append(X)
        changed = self.reward_forest.add_batch(X, rewards, ids)
        if self.terminal_forest is not None:
            changed |= self.terminal_forest.add_batch(X, terminal.astype(np.float64), ids)
        live = ~terminal
        if live.any():
            nxt = np.array([e.next_state for e in experiences])[live]
            if self.relative:
                nxt = nxt - X[live, : self.n_features]
            for i, forest in enumerate(self.feature_forests):
                changed |= forest.add_batch(X[live], nxt[:, i], ids[live])
        self.n_experiences += len(experiences)
        if changed:  # else the pack stays: no prediction moved beyond the tolerance
            self.generation += 1
            self._packed = None  # repacked at the next query
        return changed

    def query(self, state: np.ndarray, action: int, history: Sequence[int] = ()) -> Prediction:
        """Return the prediction for ``action`` in ``state`` after ``history``.

        Answered by one compiled call over the packed forests (:mod:`.packed`), which also
        builds the inputs (as :meth:`inputs`): reward and termination probability are the
        means of their forests' distributions (the reward clipped to the description's
        reward range, which a linear leaf can overshoot); the confidence is (reward +
        termination + every feature's confidence) / (n + 2). The pair is known when every
        tree of every forest answers from a leaf holding at least m examples
        (:func:`known_at`).

        Raises:
            ValueError: as :meth:`inputs`.
        """
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (self.n_features,):
            raise ValueError(
                f"state must be {self.n_features} finite numbers, got {state.tolist()}"
            )
        if not 0 <= action < self.num_actions:
            raise ValueError(f"action {action} is out of range [0, {self.num_actions})")
        if len(history) > self.history:
            raise ValueError(f"history holds {len(history)} actions; k is {self.history}")
        if self.reward_forest.n_examples == 0:
            return unknown_prediction(self.inputs(state, action, history)[: self.n_features])
        packed = self._packed if self._packed is not None else self.packed
        past = np.asarray(history, dtype=np.int64) if history else _NO_HISTORY
        status, states, probs, reward, terminal, confidence = query_state(
            packed.ints, packed.floats, state, int(action), past
        )
        x = self.inputs(state, action, history)  # raises the ValueError of a bad status
        return Prediction(states, probs, reward, terminal, confidence,
                          bool(known_at(packed.ints, packed.floats, x)))

    @property
    def packed(self) -> PackedModel:
        """The forests packed for compiled queries, tagged with the :attr:`generation`.

        It is the model as of the last update that reported a change (later updates moved
        no prediction beyond the tolerance); it is repacked after such an update, reusing
        the segments of the trees it did not replace.
        """
        if self._packed is None:
            self._packed = self._packer.pack(self, self.generation)
        return self._packed

    def copy(self) -> FactoredModel:
        """Return an independent model: training the copy leaves this one unchanged."""
        return copy.deepcopy(self)

    @property
    def nbytes(self) -> int:
        """Bytes held by every forest and the input rows they share."""
        return self.store.nbytes + sum(f.nbytes for f in self.forests)


@numba.njit(nogil=True, cache=True)
def known_at(ints, floats, x):  # pragma: no cover (compiled)
    """Return True if every tree of every forest reaches a leaf of at least m examples at ``x``.

    ``ints`` and ``floats`` are a :class:`PackedModel`'s arrays, ``x`` the inputs (as
    :meth:`FactoredModel.inputs`). This is what "known" means for a factored model, as
    R-MAX's m visits for a table: each output's prediction rests on m examples in each
    tree (generalised by the trees over their leaves' regions). A forest without examples
    (no non-terminal transition yet for the features) is unknown everywhere.
    """
    return known_views(unpack(ints, floats), x)
