"""Angle helpers. All angles are radians, wrapped to (-pi, pi]."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["angle_diff", "circular_mean", "wrap_angle"]


def wrap_angle(a: ArrayLike) -> np.ndarray | float:
    """Wrap angle(s) in rad to (-pi, pi]; scalars stay Python floats."""
    # one angle (a float, numpy float64 or a 0-d array such as d[..., 1] of one measurement):
    # Python's float % is np.mod's floor-mod, at a fifth of the array call's cost
    if isinstance(a, float) or (type(a) is np.ndarray and a.ndim == 0):
        return math.pi - (math.pi - float(a)) % (2.0 * math.pi)
    w = np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2.0 * np.pi)
    return float(w) if w.ndim == 0 else w


def angle_diff(a: ArrayLike, b: ArrayLike) -> np.ndarray | float:
    """Wrapped difference ``a - b`` in rad, in (-pi, pi]."""
    return wrap_angle(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))


def circular_mean(
    a: ArrayLike, weights: ArrayLike | None = None, axis: int = 0
) -> np.ndarray | float:
    """Weighted mean of angles in rad along ``axis`` (via the mean unit vector)."""
    a = np.asarray(a, dtype=np.float64)
    w = (
        np.ones_like(a)
        if weights is None
        else np.broadcast_to(np.asarray(weights, dtype=np.float64), a.shape)
    )
    m = np.arctan2(np.sum(w * np.sin(a), axis=axis), np.sum(w * np.cos(a), axis=axis))
    return wrap_angle(m)
