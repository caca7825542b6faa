"""Fuel World (Hester and Stone, ICDL 2010), as in the TEXPLORE release.

State ``[ns, ew, energy]``: a 21x31 open grid (``ns`` 0-20, ``ew`` 0-30, no interior walls)
and an energy level, -1-60, where -1 means the tank ran dry. Row 0 and row 20 are fuel
stations. Episodes start on a random cell with ``ns`` 7-12 and ``ew`` 0-4 with 14-18 units
of energy, and end at the goal ``(11, 24)`` or when the energy drops below 0. Actions: the
eight compass moves 0 N, 1 NE, 2 E, 3 SE, 4 S, 5 SW, 6 W, 7 NW; a diagonal move at the
border keeps only its component that stays on the grid.
"""

from __future__ import annotations

import numpy as np

from rl_common import EnvDescription, Environment, Experience
from rl_common.seeding import SeedLike
from rl_env.envs.grid import EAST, NORTH, SOUTH, WEST, Walls, slip

NUM_MOVES = 8
N, NE, E, SE, S, SW, W, NW = range(NUM_MOVES)
#: Change of ``(ns, ew)`` for each of the eight moves.
DELTAS = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))

FUEL_WALLS = Walls(21, 31)
FUEL_GOAL = (11, 24)
#: The two fuel rows: ``ns`` of the station row, and the base cost of a step taken from it
#: (normal, high-variance).
FUEL_ROWS = {0: (-21.0, -13.0), 20: (-18.0, -10.0)}
REFUEL = 20
MAX_ENERGY = 60
#: Reward of the step that empties the tank.
EMPTY_REWARD = -400.0
#: Inclusive ``(first, last)`` ranges of the start ``ns``, ``ew`` and energy.
FUEL_START = ((7, 12), (0, 4), (14, 18))


def transition(
    ns: int, ew: int, energy: int, move: int, *, highvar: bool = False
) -> tuple[int, int, int, float]:
    """Return ``(ns, ew, energy, reward)`` after carrying out ``move`` from ``(ns, ew, energy)``.

    The step spends one unit of energy, gains 20 (up to 60) if it starts on a fuel row, and
    its reward depends on the cell it starts from and on ``move`` (straight or diagonal).
    """
    energy -= 1
    on_fuel_row = ns in FUEL_ROWS
    if on_fuel_row:
        energy = min(energy + REFUEL, MAX_ENERGY)
    if energy < 0:
        reward = EMPTY_REWARD
    elif on_fuel_row:
        normal, high = FUEL_ROWS[ns]
        reward = high - 5.0 * (ew % 5) if highvar else normal - float(ew % 5)
    else:
        reward = -1.0 if move % 2 == 0 else -1.4
    dns, dew = DELTAS[move]
    if dns:
        ns, ew = FUEL_WALLS.move(ns, ew, NORTH if dns > 0 else SOUTH)
    if dew:
        ns, ew = FUEL_WALLS.move(ns, ew, EAST if dew > 0 else WEST)
    return ns, ew, energy, reward


class FuelWorld(Environment):
    """Reach the goal without running out of fuel; refuelling costs depend on the station.

    Rewards (for the cell a step starts from): -400 for the step that empties the tank
    (energy -1, which ends the episode); on fuel row 0 -21 - (ew mod 5), on row 20
    -18 - (ew mod 5) (``highvar``: -13 - 5 (ew mod 5) and -10 - 5 (ew mod 5)); elsewhere -1 for
    a straight move and -1.4 for a diagonal one, including the step onto the goal. Stochastic:
    a move goes as intended with probability 0.8, else to a neighbouring compass direction,
    0.1 each side (N slips to NE or NW). Start states are random in both versions.

    Args:
        highvar: fuel costs vary five times as much along a row.
        stochastic: noisy moves (the release's default).
        seed: seed of the one random stream (start states, noise and seed experiences).
    """

    def __init__(
        self, *, highvar: bool = False, stochastic: bool = True, seed: SeedLike = None
    ) -> None:
        title = "Fuel World"
        if highvar:
            title += " (high-variance fuel costs)"
        if not stochastic:
            title += " (deterministic)"
        super().__init__(
            EnvDescription(
                num_actions=NUM_MOVES,
                min_state=np.array([0.0, 0.0, -1.0]),
                max_state=np.array([20.0, 30.0, float(MAX_ENERGY)]),
                max_reward=0.0,
                reward_range=-EMPTY_REWARD,
                episodic=True,
                stochastic=stochastic,
                title=title,
            ),
            seed=seed,
        )
        self.highvar = highvar
        self.ns = self.ew = self.energy = 0
        self.reset()

    def sensation(self) -> np.ndarray:
        """Return ``[ns, ew, energy]``."""
        return np.array([self.ns, self.ew, self.energy], dtype=np.float64)

    def terminal(self) -> bool:
        """Return True at the goal or once the energy is below 0."""
        return (self.ns, self.ew) == FUEL_GOAL or self.energy < 0

    def reset(self) -> None:
        """Start on a random cell near the west edge with a random 14-18 units of energy."""
        self.ns, self.ew, self.energy = (
            int(self.rng.integers(lo, hi + 1)) for lo, hi in FUEL_START
        )

    def seed_experiences(self) -> list[Experience]:
        """Return four seeds, drawn from the random stream; the current state is unchanged.

        1. A random move onto the goal from the neighbouring cell, energy 2-40.
        2. A random move from row 0 (``ew`` 1-29, energy 2-40).
        3. The same from row 20.
        4. A random move with energy 0 from ``ns`` 1-19, ``ew`` 1-22: the tank runs dry.

        Each shows the intended move (the most likely outcome).
        """
        rng = self.rng

        def draw(lo: int, hi: int) -> int:
            return int(rng.integers(lo, hi + 1))

        into_goal = draw(0, NUM_MOVES - 1)
        dns, dew = DELTAS[into_goal]
        starts = [
            (FUEL_GOAL[0] - dns, FUEL_GOAL[1] - dew, draw(2, 40), into_goal),
            (0, draw(1, 29), draw(2, 40), draw(0, NUM_MOVES - 1)),
            (20, draw(1, 29), draw(2, 40), draw(0, NUM_MOVES - 1)),
            (draw(1, 19), draw(1, 22), 0, draw(0, NUM_MOVES - 1)),
        ]
        seeds = []
        for ns, ew, energy, move in starts:
            after = transition(ns, ew, energy, move, highvar=self.highvar)
            seeds.append(
                Experience(
                    np.array([ns, ew, energy], dtype=np.float64),
                    move,
                    after[3],
                    np.array(after[:3], dtype=np.float64),
                    after[:2] == FUEL_GOAL or after[2] < 0,
                )
            )
        return seeds

    def _apply(self, action: int) -> float:
        move = action
        if self.stochastic:
            move = slip(self.rng, action, (action + 1) % NUM_MOVES, (action - 1) % NUM_MOVES)
        self.ns, self.ew, self.energy, reward = transition(
            self.ns, self.ew, self.energy, move, highvar=self.highvar
        )
        return reward
