"""Stocks (Strehl, Diuk and Littman 2007), as in the TEXPLORE release.

A non-episodic portfolio task with ``nsectors`` sectors of ``nstocks`` stocks each. State:
``nsectors`` ownership bits (1 if the sector is owned), then ``nsectors * nstocks`` rising
bits, sector by sector (feature ``nsectors + i * nstocks + j`` is stock ``j`` of sector
``i``). Actions: ``0 .. nsectors - 1`` buy or sell (toggle) that sector; ``nsectors`` does
nothing.
"""

from __future__ import annotations

import numpy as np

from rl_common import EnvDescription, Environment
from rl_common.seeding import SeedLike


class Stocks(Environment):
    """Own the sectors whose stocks are rising; never terminal.

    After the action changes the ownership, the reward is +1 for every rising and -1 for every
    falling stock of every owned sector. Then each stock of a sector rises on the next step
    with probability 0.1 + 0.8 x (fraction of the sector's stocks rising now); deterministic:
    a stock rises if that probability exceeds 0.5 (more than half the sector rising). Start
    bits are uniformly random in both versions.

    Args:
        nsectors: number of sectors (>= 1).
        nstocks: number of stocks per sector (>= 1).
        stochastic: random price movements (the release's default).
        seed: seed of the one random stream (start states and price movements).

    Raises:
        ValueError: if ``nsectors`` or ``nstocks`` is below 1.
    """

    def __init__(
        self,
        *,
        nsectors: int = 3,
        nstocks: int = 3,
        stochastic: bool = True,
        seed: SeedLike = None,
    ) -> None:
        if nsectors < 1 or nstocks < 1:
            raise ValueError(f"nsectors and nstocks must be >= 1, got {nsectors}, {nstocks}")
        total = nsectors * nstocks
        super().__init__(
            EnvDescription(
                num_actions=nsectors + 1,
                min_state=np.zeros(nsectors + total),
                max_state=np.ones(nsectors + total),
                max_reward=float(total),
                reward_range=2.0 * total,
                episodic=False,
                stochastic=stochastic,
                title=f"Stocks ({nsectors} sectors x {nstocks} stocks)"
                + ("" if stochastic else " (deterministic)"),
            ),
            seed=seed,
        )
        self.nsectors = nsectors
        self.nstocks = nstocks
        self.owned = np.zeros(nsectors, dtype=bool)
        self.rising = np.zeros((nsectors, nstocks), dtype=bool)
        self.reset()

    def sensation(self) -> np.ndarray:
        """Return the ownership bits followed by the rising bits, sector by sector."""
        return np.concatenate([self.owned, self.rising.ravel()]).astype(np.float64)

    def terminal(self) -> bool:
        """Return False: the task never ends."""
        return False

    def reset(self) -> None:
        """Draw every ownership and rising bit uniformly at random."""
        bits = self.rng.integers(0, 2, self.nsectors * (1 + self.nstocks)).astype(bool)
        self.owned = bits[: self.nsectors].copy()
        self.rising = bits[self.nsectors :].reshape(self.nsectors, self.nstocks).copy()

    def _apply(self, action: int) -> float:
        if action < self.nsectors:
            self.owned[action] = not self.owned[action]
        per_sector = 2 * self.rising.sum(axis=1) - self.nstocks
        reward = float(per_sector[self.owned].sum())
        p_rise = 0.1 + 0.8 * self.rising.mean(axis=1, keepdims=True)
        if self.stochastic:
            self.rising = self.rng.random(self.rising.shape) < p_rise
        else:
            self.rising = np.broadcast_to(p_rise > 0.5, self.rising.shape).copy()
        return reward
