"""Reflection-probability maps (counting model) from beams with Gaussian range distributions.

For a beam with range ``r ~ N(mu, sigma²)`` the cell covering distances ``[a, b)`` along it gets
``hits += P(a <= r < b)`` (the probability mass that ends in it) and ``misses += P(r >= b)``
(the mass that passes through it); the reflection probability is ``hits / (hits + misses)``.
A beam with ``sigma -> 0`` reduces to the classic hit/miss counting. Vectorised over beams and
samples along them.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

from robopercept.core.errors import InvalidInputError
from robopercept.types import GridMap, RangeScan

__all__ = ["integrate_beams"]


def integrate_beams(
    grid: GridMap,
    pose: np.ndarray,
    scan: RangeScan,
    max_range: float | None = None,
    min_sigma: float = 0.02,
) -> GridMap:
    """Add one scan taken at robot ``pose (3,)`` (x y theta) to ``grid`` (hits/misses layers) in place."""
    if grid.hits is None or grid.misses is None:
        raise InvalidInputError(
            "grid: expected a reflection map (GridMap.zeros(..., reflection=True))"
        )
    valid = scan.valid
    mu = scan.range[valid]
    sig = np.sqrt(np.maximum(scan.range_var[valid] if scan.range_var is not None else 0.0, 0.0))
    sig = np.maximum(sig, min_sigma)
    ang = pose[2] + scan.bearing[valid]
    rmax = float(
        max_range
        if max_range is not None
        else min(scan.max_range, float(np.max(mu + 3 * sig, initial=1.0)))
    )
    step = grid.resolution / 2
    edges = np.arange(0.0, rmax + step, step)  # sample intervals along the beam
    a, b = edges[:-1], edges[1:]
    mid = 0.5 * (a + b)
    xy = pose[:2] + mid[None, :, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)[:, None, :]
    rc, inside = grid.world_to_cell(xy.reshape(-1, 2))
    nb, ns = len(mu), len(mid)
    flat = np.where(inside, rc[:, 0] * grid.shape[1] + rc[:, 1], -1).reshape(nb, ns)
    # runs of consecutive samples in the same cell: one (entry, exit) interval per cell per beam
    start = np.ones((nb, ns), dtype=bool)
    start[:, 1:] = flat[:, 1:] != flat[:, :-1]
    end = np.ones((nb, ns), dtype=bool)
    end[:, :-1] = start[:, 1:]
    bi, si = np.nonzero(start)
    _, ei = np.nonzero(end)
    cell = flat[bi, si]
    entry, exit_ = a[si], b[ei]
    z_in = (entry - mu[bi]) / sig[bi]
    z_out = (exit_ - mu[bi]) / sig[bi]
    p_hit = ndtr(z_out) - ndtr(z_in)
    p_miss = 1.0 - ndtr(z_out)
    m = (cell >= 0) & ((p_hit > 1e-6) | (p_miss > 1e-6))
    np.add.at(grid.hits.reshape(-1), cell[m], p_hit[m])
    np.add.at(grid.misses.reshape(-1), cell[m], p_miss[m])
    return grid
