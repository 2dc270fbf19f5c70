"""Unscented Kalman filter with scaled (van der Merwe) sigma points.

User ``mean`` / ``residual`` / ``add`` hooks make angles average, subtract and add correctly;
they are named as in :func:`~robopercept.filters.ekf_update` (``residual`` is the measurement
residual there and in :func:`ukf_update`; ``state_residual`` / ``state_mean`` act on states). The matrix square
root escalates jitter when Cholesky fails instead of raising (a known failure of peers' UKFs).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from robopercept.core.errors import InvalidInputError, ShapeError
from robopercept.core.validate import as_array
from robopercept.filters.gaussian import (
    GATED,
    OK,
    REPAIRED,
    SINGULAR,
    SKIPPED_NONFINITE,
    UpdateResult,
    check_cov,
    check_prediction,
    ensure_pd,
    spd_inverse,
    symmetrize,
)

__all__ = [
    "MerweSigmaPoints",
    "UnscentedKalmanFilter",
    "robust_cholesky",
    "ukf_predict",
    "ukf_update",
]

MeanFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
ResFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def robust_cholesky(A: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a symmetric PSD matrix, adding growing jitter when needed."""
    if A.ndim == 2 and A.dtype == np.float64:
        # LAPACK directly (as ensure_pd): np.linalg.cholesky's call overhead was 22 of a UKF
        # step's 150 us for 3 x 3, and it raises where dpotrf returns a code
        L, info = lapack.dpotrf(A, lower=1, clean=1)
        if info == 0:
            return L
    else:
        try:
            return np.linalg.cholesky(A)
        except np.linalg.LinAlgError:
            pass
    A = symmetrize(A)
    scale = max(float(np.max(np.abs(np.diag(A)))), 1e-300)
    for k in range(10):
        try:
            return np.linalg.cholesky(
                A + (0.0 if k == 0 else scale * 10.0 ** (k - 13)) * np.eye(len(A))
            )
        except np.linalg.LinAlgError:
            continue
    A, _ = ensure_pd(A)
    return np.linalg.cholesky(A)


@dataclass(frozen=True)
class MerweSigmaPoints:
    """``2n + 1`` scaled sigma points; the defaults (alpha 1, beta 2, kappa 0) keep every
    covariance weight non-negative, so the predicted covariance stays PSD."""

    n: int
    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0

    def __post_init__(self) -> None:
        # reliability D30: n = 0 or alpha = 0 divided by zero deep inside the first predict
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 1:
            raise InvalidInputError(
                f"MerweSigmaPoints.n: expected a state dimension >= 1, got {self.n!r}"
            )
        for name in ("alpha", "beta", "kappa"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise InvalidInputError(
                    f"MerweSigmaPoints.{name}: expected a finite number, got {v!r}"
                )
        if self.alpha <= 0 or self.n + self.kappa <= 0:
            raise InvalidInputError(
                f"MerweSigmaPoints: expected alpha > 0 and n + kappa > 0, got alpha={self.alpha}, n + kappa={self.n + self.kappa}"
            )

    @property
    def lam(self) -> float:
        return self.alpha**2 * (self.n + self.kappa) - self.n

    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        w = self.__dict__.get("_w")
        if w is None:
            w = self._weights()
            self.__dict__["_w"] = w
        return w

    def _weights(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.n + self.lam
        Wm = np.full(2 * self.n + 1, 0.5 / c)
        Wc = Wm.copy()
        Wm[0] = self.lam / c
        Wc[0] = self.lam / c + 1.0 - self.alpha**2 + self.beta
        return Wm, Wc

    def points(self, x: np.ndarray, P: np.ndarray, add: ResFn | None = None) -> np.ndarray:
        U = robust_cholesky((self.n + self.lam) * P).T  # rows are the offsets
        offs = np.concatenate([np.zeros((1, self.n)), U, -U])
        return add(np.broadcast_to(x, offs.shape), offs) if add else x + offs


def _wmean(s: np.ndarray, Wm: np.ndarray) -> np.ndarray:
    return Wm @ s


def ukf_predict(
    x: np.ndarray,
    P: np.ndarray,
    fx: Callable[[np.ndarray], np.ndarray],
    Q: np.ndarray,
    points: MerweSigmaPoints,
    *,
    state_mean: MeanFn | None = None,
    state_residual: ResFn | None = None,
    add: ResFn | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Propagate sigma points through ``fx`` (a function of ``(2n+1, n)`` rows).

    ``state_mean(sigmas, weights)``, ``state_residual(a, b)`` and ``add(x, dx)`` replace the
    weighted mean, subtraction and addition of states (e.g. for headings)."""
    Wm, Wc = points.weights()
    sf = np.asarray(fx(points.points(x, P, add)), dtype=np.float64)
    xm = (state_mean or _wmean)(sf, Wm)
    d = state_residual(sf, xm) if state_residual else sf - xm
    Pn = (d * Wc[:, None]).T @ d + Q
    Pn = (Pn + Pn.T) * 0.5
    check_prediction(xm, Pn, Q)
    return xm, Pn


def ukf_update(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    hx: Callable[[np.ndarray], np.ndarray],
    R: np.ndarray,
    points: MerweSigmaPoints,
    *,
    z_mean: MeanFn | None = None,
    residual: ResFn | None = None,
    state_residual: ResFn | None = None,
    add: ResFn | None = None,
    gate: float | None = None,
) -> UpdateResult:
    """Update with ``z = h(x) + v``; ``hx`` maps ``(2n+1, n)`` sigma points to ``(2n+1, m)``.

    ``residual(z, z_hat)``, ``add(x, dx)`` and ``gate`` as in :func:`ekf_update`;
    ``z_mean(sigmas, weights)`` and ``state_residual(a, b)`` for angular measurements/states."""
    z = np.asarray(z, dtype=np.float64)
    m = len(z)
    if not np.isfinite(z.sum()):
        return UpdateResult(
            x, P, np.full(m, np.nan), np.full((m, m), np.nan), np.nan, SKIPPED_NONFINITE
        )
    Wm, Wc = points.weights()
    sig = points.points(x, P, add)
    sz = np.asarray(hx(sig), dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    if sz.shape != (len(sig), m) or R.shape != (m, m):  # reliability D30
        raise ShapeError(
            f"hx(sigmas) and R: expected shapes ({len(sig)}, {m}) and ({m}, {m}), got {sz.shape} and {R.shape}"
        )
    zm = (z_mean or _wmean)(sz, Wm)
    dz = residual(sz, zm) if residual else sz - zm
    dx = state_residual(sig, x) if state_residual else sig - x
    S = symmetrize((dz * Wc[:, None]).T @ dz + R)
    Pxz = (dx * Wc[:, None]).T @ dz
    y = residual(z[None], zm)[0] if residual else z - zm
    if not math.isfinite(sum(y.tolist()) + sum(S.ravel().tolist())):  # h(sigmas) gave NaN/Inf
        return UpdateResult(x, P, y, S, np.nan, SKIPPED_NONFINITE)
    Si = spd_inverse(S)
    if Si is None:
        return UpdateResult(x, P, y, S, np.nan, SINGULAR)
    nis = float(y @ Si @ y)
    if gate is not None and nis > gate:
        return UpdateResult(x, P, y, S, nis, GATED)
    K = Pxz @ Si
    step = K @ y
    xn = add(x[None], step[None])[0] if add else x + step
    Pn, repaired = ensure_pd(P - K @ S @ K.T)
    return UpdateResult(xn, Pn, y, S, nis, REPAIRED if repaired else OK)


class UnscentedKalmanFilter:
    """Stateful UKF over :func:`ukf_predict` / :func:`ukf_update`."""

    def __init__(
        self,
        x: np.ndarray,
        P: np.ndarray,
        points: MerweSigmaPoints | None = None,
        *,
        state_mean: MeanFn | None = None,
        state_residual: ResFn | None = None,
        add: ResFn | None = None,
    ) -> None:
        self.x = as_array(np.asarray(x, dtype=np.float64).reshape(-1), "x").copy()
        self.P = check_cov(P, "P", len(self.x))
        self.points = points or MerweSigmaPoints(len(self.x))
        self.state_mean, self.state_residual, self.add = state_mean, state_residual, add
        self.status: Counter[str] = Counter()
        self.last: UpdateResult | None = None

    def predict(self, fx: Callable[[np.ndarray], np.ndarray], Q: np.ndarray) -> None:
        self.x, self.P = ukf_predict(
            self.x,
            self.P,
            fx,
            Q,
            self.points,
            state_mean=self.state_mean,
            state_residual=self.state_residual,
            add=self.add,
        )

    def update(
        self, z: np.ndarray, hx: Callable[[np.ndarray], np.ndarray], R: np.ndarray, **kw: object
    ) -> UpdateResult:
        r = ukf_update(
            self.x,
            self.P,
            z,
            hx,
            R,
            self.points,
            state_residual=self.state_residual,
            add=self.add,
            **kw,  # type: ignore[arg-type]
        )
        self.status[r.status] += 1
        self.last = r
        if r.applied:
            self.x, self.P = r.x, r.P
        return r


__all__ += ["GATED", "OK", "REPAIRED", "SINGULAR", "SKIPPED_NONFINITE"]
