"""Covariance checks shared by the probabilistic types."""

from __future__ import annotations

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array


def covariance(cov: object, name: str, dim: int, tol: float = 1e-9) -> np.ndarray:
    """Return a finite, symmetric, positive semi-definite ``(dim, dim)`` float64 matrix."""
    c = as_array(cov, name, shape=(dim, dim))
    scale = max(1.0, float(np.abs(c).max(initial=0.0)))
    asym = float(np.abs(c - c.T).max(initial=0.0))
    if asym > tol * scale:
        raise InvalidInputError(f"{name}: expected a symmetric matrix, max |C - C^T| = {asym:.3g}")
    if dim:
        lam = float(np.linalg.eigvalsh(0.5 * (c + c.T)).min())
        if lam < -tol * scale:
            raise InvalidInputError(
                f"{name}: expected a positive semi-definite matrix, smallest eigenvalue {lam:.3g}"
            )
    return c


def covariance_stack(cov: object, name: str, n: int, dim: int, tol: float = 1e-9) -> np.ndarray:
    """Validate ``(n, dim, dim)`` covariances (vectorised eigenvalue check)."""
    c = as_array(cov, name, shape=(n, dim, dim))
    if n == 0:
        return c
    scale = np.maximum(1.0, np.abs(c).max(axis=(1, 2)))
    asym = np.abs(c - np.swapaxes(c, 1, 2)).max(axis=(1, 2))
    bad = np.flatnonzero(asym > tol * scale)
    if bad.size:
        raise InvalidInputError(
            f"{name}[{bad[0]}]: expected a symmetric matrix, max |C - C^T| = {asym[bad[0]]:.3g}"
        )
    lam = np.linalg.eigvalsh(0.5 * (c + np.swapaxes(c, 1, 2)))[:, 0]
    bad = np.flatnonzero(lam < -tol * scale)
    if bad.size:
        raise InvalidInputError(
            f"{name}[{bad[0]}]: expected positive semi-definite, smallest eigenvalue {lam[bad[0]]:.3g}"
        )
    return c
