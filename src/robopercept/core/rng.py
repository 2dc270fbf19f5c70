"""Seeded randomness: every random choice goes through an explicit ``numpy.random.Generator``."""

from __future__ import annotations

import numpy as np

__all__ = ["make_rng"]


def make_rng(seed: int | np.random.Generator | None = 0) -> np.random.Generator:
    """Return ``seed`` if it is a Generator, else a PCG64 Generator seeded with it.

    ``None`` is allowed only for explicitly non-reproducible use; library defaults pass ``0``.
    """
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)
