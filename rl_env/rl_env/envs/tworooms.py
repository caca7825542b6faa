"""Two Rooms, with optional action delay, as in the TEXPLORE release.

State ``[ns, ew]`` on a 5x11 grid split by a one-cell-thick wall in column 5 whose only
doorway is ``(2, 5)``. Episodes start on a random cell of the east room (columns 6-10) and end
at the goal ``(1, 1)`` in the west room. Actions: 0 north, 1 south, 2 east, 3 west.

With ``delay`` d > 0 actions go through a queue: the action given to ``apply`` at step t is
carried out at step t + d, and each of the first d steps of an episode carries out nothing.
The queue is not part of the state, so the task is only partially observable.
"""

from __future__ import annotations

import numpy as np

from rl_common import EnvDescription, Experience
from rl_common.seeding import SeedLike
from rl_env.envs.delay import DelayLine
from rl_env.envs.fourrooms import RoomWorld
from rl_env.envs.grid import SOUTH, WEST, Walls

#: The release's map: column 5 is wall except the doorway (2, 5), open only east-west.
TWO_ROOMS_WALLS = Walls(
    5,
    11,
    east_of=[(ns, ew) for ns in (0, 1, 3, 4) for ew in (4, 5)],
    north_of=[(1, 5), (2, 5)],
)
TWO_ROOMS_GOAL = (1, 1)
TWO_ROOMS_DOORWAY = (2, 5)
#: Inclusive ``(first, last)`` rows and columns of the start region (the east room).
TWO_ROOMS_START = ((0, 4), (6, 10))
#: Queue entry that carries out no move (fills the queue at the start of an episode).
NO_OP = -1


class TwoRooms(RoomWorld):
    """The two-room navigation task.

    Rewards: -1 per step (also into a wall, and for a step that carries out no queued action),
    0 for the step that reaches the goal, which ends the episode. Stochastic: a move goes as
    intended with probability 0.8, else to one of the two perpendicular directions (0.1 each).
    Start cells are random in both versions.

    Args:
        delay: number of steps between an action and its effect (>= 0).
        stochastic: noisy moves (the release's default).
        seed: seed of the one random stream (start states and noise).

    Raises:
        ValueError: if ``delay`` is negative.
    """

    def __init__(
        self, *, delay: int = 0, stochastic: bool = True, seed: SeedLike = None
    ) -> None:
        title = "Two Rooms"
        if delay:
            title += f" (action delay {delay})"
        if not stochastic:
            title += " (deterministic)"
        super().__init__(
            EnvDescription(
                num_actions=4,
                min_state=np.zeros(2),
                max_state=np.array([4.0, 10.0]),
                max_reward=0.0,
                reward_range=1.0,
                episodic=True,
                stochastic=stochastic,
                title=title,
            ),
            TWO_ROOMS_WALLS,
            TWO_ROOMS_GOAL,
            TWO_ROOMS_START,
            seed=seed,
        )
        self.delay = delay
        self._actions: DelayLine[int] = DelayLine(delay)
        self.reset()

    @property
    def pending_actions(self) -> tuple[int, ...]:
        """Return the queued actions, next to be carried out first (``NO_OP`` for none)."""
        return self._actions.pending

    def reset(self) -> None:
        """Move to a random cell of the east room and fill the queue with ``NO_OP``."""
        super().reset()
        self._actions.fill(NO_OP)

    def seed_experiences(self) -> list[Experience]:
        """Return two seeds: the step south into the goal and the step west into the doorway.

        Each shows the intended move (the most likely outcome), as if the queue held the same
        action; the current state is left unchanged.
        """
        seeds = []
        for (ns, ew), action in (((2, 1), SOUTH), ((2, 6), WEST)):
            after = self.walls.move(ns, ew, action)
            reached = after == self.goal
            seeds.append(
                Experience(
                    np.array([ns, ew], dtype=np.float64),
                    action,
                    0.0 if reached else -1.0,
                    np.array(after, dtype=np.float64),
                    reached,
                )
            )
        return seeds

    def _apply(self, action: int) -> float:
        action = self._actions.push(action)
        if action != NO_OP:
            self._move(action)
        return self._step_reward()
