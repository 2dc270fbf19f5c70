"""Vectorised 2-D ray casting against wall segments (beams x segments, no Python loops)."""

from __future__ import annotations

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array

__all__ = ["cast_rays"]

#: beams per block, so the (beams x segments) temporaries stay small
_BLOCK = 256


def cast_rays(
    origin: np.ndarray, angles: np.ndarray, segments: np.ndarray, max_range: float = np.inf
) -> tuple[np.ndarray, np.ndarray]:
    """Distance from ``origin (2,)`` m along world-frame ``angles (B,)`` rad to the nearest of
    ``segments (S, 4)`` given as ``x1 y1 x2 y2`` m.

    Returns ``ranges (B,)`` (NaN where nothing is hit within ``max_range``) and ``hit_index (B,)``
    (segment index, -1 for no hit). Exact up to floating point (solves the 2x2 line system).
    """
    o = as_array(origin, "origin", shape=(2,))
    ang = as_array(np.ravel(angles), "angles")
    seg = as_array(segments, "segments", shape=(None, 4))
    if len(seg) == 0:
        return np.full(len(ang), np.nan), np.full(len(ang), -1, dtype=np.int64)
    if not max_range > 0:
        raise InvalidInputError(f"max_range: expected > 0 m, got {max_range}")
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    p = seg[:, :2] - o  # segment start relative to the origin
    e = seg[:, 2:] - seg[:, :2]
    ranges = np.full(len(ang), np.inf)
    idx = np.full(len(ang), -1, dtype=np.int64)
    cross_pe = p[:, 0] * e[:, 1] - p[:, 1] * e[:, 0]  # (S,)
    with np.errstate(divide="ignore", invalid="ignore"):
        for s in range(0, len(ang), _BLOCK):
            db = d[s : s + _BLOCK]
            den = db[:, :1] * e[None, :, 1] - db[:, 1:] * e[None, :, 0]  # cross(d, e): (B, S)
            t = cross_pe[None, :] / den
            u = (p[None, :, 0] * db[:, 1:] - p[None, :, 1] * db[:, :1]) / den  # cross(p, d) / den
            ok = (den != 0) & (t > 1e-12) & (u >= 0.0) & (u <= 1.0)
            t = np.where(ok, t, np.inf)
            j = np.argmin(t, axis=1)
            ranges[s : s + _BLOCK] = t[np.arange(len(db)), j]
            idx[s : s + _BLOCK] = j
    miss = ~(ranges <= max_range)
    ranges[miss] = np.nan
    idx[miss] = -1
    return ranges, idx
