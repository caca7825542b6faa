"""Model-based simulation (MBS) for a known action delay k (Walsh et al., 2009).

With a delay of k steps, the action chosen at step t takes effect at step t + k. MBS
learns the undelayed model, from experiences relabelled with the action that actually took
effect, and acts by predicting the state the pending k actions will lead to (following the
most likely transition of each) and planning from that state.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from rl_agent.models.model import Model
from rl_agent.planners.base import Planner
from rl_common import Experience


class MBS(Planner):
    """Wraps a planner of the undelayed domain (the original used value iteration).

    Args:
        planner: plans on the undelayed model.
        delay: k, the known number of steps between an action and its effect (>= 1).

    Raises:
        ValueError: if ``delay`` < 1.
    """

    def __init__(self, planner: Planner, delay: int) -> None:
        if delay < 1:
            raise ValueError(f"MBS needs a delay >= 1, got {delay}")
        self.planner = planner
        self.delay = delay
        self.model: Model | None = None
        self._pending: deque[int] = deque()

    def set_model(self, model: Model) -> None:
        """Plan on ``model`` (the undelayed model) from now on."""
        self.model = model
        self.planner.set_model(model)

    def effective(self, experience: Experience) -> Experience | None:
        """Note the experience's action as pending; return what the model should learn.

        Returns:
            The experience relabelled with the action chosen ``delay`` steps before it,
            which is the one that took effect, or None in the first ``delay`` steps of an
            episode, when no chosen action has taken effect yet.
        """
        self._pending.append(experience.action)
        if len(self._pending) <= self.delay:
            return None
        action = self._pending.popleft()
        return Experience(
            experience.state, action, experience.reward, experience.next_state,
            experience.terminal,
        )

    def predicted_state(self, state: np.ndarray) -> np.ndarray:
        """Return the state the pending actions lead to, most likely transitions taken."""
        assert self.model is not None, "set_model first"
        current = np.asarray(state, dtype=np.float64)
        for action in self._pending:
            current = self.model.query(current, action).most_likely()
        return current

    def observe(self, experience: Experience) -> None:
        """Pass an (already relabelled) experience on to the wrapped planner."""
        self.planner.observe(experience)

    def plan_on_new_model(self) -> None:
        """Re-plan the wrapped planner."""
        self.planner.plan_on_new_model()

    def best_action(self, state: np.ndarray, history: Sequence[int] = ()) -> int:
        """Return the wrapped planner's action for the predicted current state."""
        return self.planner.best_action(self.predicted_state(state))

    def set_first(self) -> None:
        """Start an episode: no action is pending."""
        self._pending.clear()
        self.planner.set_first()
