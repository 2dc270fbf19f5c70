"""Contract for the stateful Gaussian filters (KF, EKF, UKF and plug-ins with their shape)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy import stats

from robopercept.core.errors import InvalidInputError

__all__ = ["check_filter"]


def check_filter(
    make: Callable[[np.ndarray, np.ndarray], Any],
    predict: Callable[[Any, np.ndarray, np.ndarray], None],
    update: Callable[[Any, np.ndarray, np.ndarray, np.ndarray], Any],
    steps: int = 400,
    seed: int = 0,
) -> None:
    """Assert the filter contract on a 2-D constant-velocity model with position measurements.

    ``make(x0, P0)`` builds the filter; ``predict(f, F, Q)`` and ``update(f, z, H, R)`` adapt
    its calls (for an EKF/UKF: pass ``F @ x`` / ``h`` callables). Checked:

    - consistency: the time-averaged NEES of the estimate lies in its 99.9 % chi-square interval;
    - ``update`` returns an ``UpdateResult`` whose ``status`` is ``ok`` on good data;
    - a NaN measurement is skipped (``skipped_nonfinite``), the state unchanged;
    - covariances stay symmetric positive definite;
    - a non-PSD or NaN initial state and a NaN ``Q`` raise ``InvalidInputError``.
    """
    rng = np.random.default_rng(seed)
    dt = 0.1
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]) * 0.5
    H = np.array([[1.0, 0.0]])
    R = np.array([[0.04]])
    truth = np.array([0.0, 1.0])
    P0 = np.diag([1.0, 1.0])
    f = make(truth + rng.multivariate_normal(np.zeros(2), P0), P0)
    nees = []
    for k in range(steps):
        truth = F @ truth + rng.multivariate_normal(np.zeros(2), Q)
        predict(f, F, Q)
        z = H @ truth + rng.normal(0.0, 0.2, 1)
        r = update(f, z, H, R)
        assert r.status == "ok", f"step {k}: status {r.status} on good data"
        e = truth - f.x
        nees.append(float(e @ np.linalg.solve(f.P, e)))
        assert np.allclose(f.P, f.P.T) and np.all(np.linalg.eigvalsh(f.P) > 0)
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], 2 * steps) / steps
    mean = float(np.mean(nees))
    assert lo < mean < hi, f"mean NEES {mean:.3f} outside the 99.9 % interval ({lo:.3f}, {hi:.3f})"
    x_before, P_before = f.x.copy(), f.P.copy()
    r = update(f, np.array([np.nan]), H, R)
    assert r.status == "skipped_nonfinite"
    np.testing.assert_array_equal(f.x, x_before)
    np.testing.assert_array_equal(f.P, P_before)
    for bad in (-np.eye(2), np.array([[1.0, np.nan], [np.nan, 1.0]])):
        try:
            make(np.zeros(2), bad)
        except InvalidInputError:
            continue
        raise AssertionError(f"no InvalidInputError for P0 = {bad.tolist()}")
    try:
        predict(f, F, np.full((2, 2), np.nan))
    except InvalidInputError:
        return
    raise AssertionError("no InvalidInputError for a NaN Q")
