"""The one seeding path: every random stream in the project is a ``numpy.random.Generator``."""

from __future__ import annotations

import numpy as np

SeedLike = int | np.random.Generator | None


def make_rng(seed: SeedLike = None) -> np.random.Generator:
    """Return a generator for ``seed``.

    Args:
        seed: an int (reproducible stream), an existing generator (returned as is, so that
            several components can share one stream), or None (fresh OS entropy).

    Raises:
        TypeError: if ``seed`` is of another type (a float or a bool, for example).
        ValueError: if ``seed`` is a negative int.
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None:
        return np.random.default_rng()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        kind = type(seed).__name__
        raise TypeError(f"seed must be an int, a numpy Generator or None, not {kind}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return np.random.default_rng(int(seed))


def spawn_rngs(parent: np.random.Generator, n: int) -> list[np.random.Generator]:
    """Return ``n`` independent child streams of ``parent`` (``SeedSequence.spawn``).

    Each call draws new children (the parent's seed sequence counts the children it
    spawned), so a component rebuilt later gets fresh streams that are still reproducible
    from the parent's seed. Spawning draws nothing from ``parent`` itself.

    Raises:
        ValueError: if ``n`` is negative.
        TypeError: if ``parent``'s bit generator was not made from a seed sequence.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    return parent.spawn(n)
