"""Small numerical helpers shared by the Lie-group classes."""

from __future__ import annotations

import numpy as np

from robopercept.core.validate import as_array, as_points

_EPS = 1e-8


def hat3(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix of a 3-vector: ``hat3(w) @ v == cross(w, v)``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vec(x: object, name: str, n: int) -> np.ndarray:
    return as_array(x, name, shape=(n,))


def points(x: object, name: str, dim: int) -> tuple[np.ndarray, bool]:
    """Return ``(N, dim)`` points and whether the input was a single ``(dim,)`` point."""
    single = np.ndim(x) == 1
    return as_points(x, name, dim), single
