"""The interface of environment models: what a planner asks of a learned model."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntFlag

import numpy as np

from rl_common import Experience

#: How much a prediction must move for a model to report a change: 1e-3 of probability for
#: discrete outputs (the factored model's ``min_prob``: next states rarer than that are dropped
#: anyway), 1e-3 of the output's range for continuous ones and for expected rewards.
TOLERANCE = 1e-3


class Change(IntFlag):
    """What a model update may have changed in the model's predictions (falsy: nothing).

    Changes are measured against the model as it was at the last reported change, so that
    small moves below :data:`TOLERANCE` add up until they are reported.
    """

    NONE = 0
    OUTCOMES = 1
    """Next states, their probabilities, the reward, the termination or the known flag."""
    CONFIDENCE = 2
    """The confidence only (no planner reads it; exploration bonuses may)."""
    ALL = OUTCOMES | CONFIDENCE


@dataclass(frozen=True)
class Prediction:
    """What a model predicts for taking an action in a state.

    Attributes:
        next_states: the possible next states, ``(k, n_features)`` (k >= 1).
        probs: their probabilities, ``(k,)``, positive, summing to 1.
        reward: the expected reward.
        terminal: the probability that the action ends the episode, in [0, 1].
        confidence: how sure the model is, in [0, 1] (1 = certain).
        known: False when the model has no data to go on for this state and action
            (exploration then treats the pair as unknown).
    """

    next_states: np.ndarray
    probs: np.ndarray
    reward: float
    terminal: float
    confidence: float
    known: bool

    def most_likely(self) -> np.ndarray:
        """Return the most probable next state (the first of equally likely ones)."""
        return self.next_states[int(np.argmax(self.probs))]

    def mean(self) -> np.ndarray:
        """Return the probability-weighted mean next state."""
        return self.probs @ self.next_states


def unknown_prediction(state: np.ndarray) -> Prediction:
    """Return the prediction for a pair without data: stay in place, reward -0.001."""
    return Prediction(
        next_states=np.asarray(state, dtype=np.float64)[None, :].copy(),
        probs=np.ones(1),
        reward=-0.001,
        terminal=0.0,
        confidence=0.0,
        known=False,
    )


class Model(ABC):
    """A learned model of the environment's transitions, rewards and terminations."""

    @abstractmethod
    def update(self, experiences: Sequence[Experience]) -> Change:
        """Train on ``experiences`` (in order); return what in the predictions may have changed.

        A model that cannot tell returns ``Change.ALL`` whenever it learnt anything.
        """

    @abstractmethod
    def query(self, state: np.ndarray, action: int) -> Prediction:
        """Return the prediction for taking ``action`` in ``state``.

        Raises:
            ValueError: if the state has the wrong length or is not finite, or the action is
                out of range.
        """

    @abstractmethod
    def copy(self) -> Model:
        """Return an independent model: training the copy leaves this one unchanged."""
