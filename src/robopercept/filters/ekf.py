"""Extended Kalman filter: pure ``ekf_predict`` / ``ekf_update`` and a thin stateful class.

The update uses the Joseph form and symmetrises, skips (with a status) measurements that are
not finite, fail the optional NIS gate or give a singular innovation covariance, and repairs
the posterior covariance if round-off makes it indefinite.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable

import numpy as np

from robopercept.core.errors import ShapeError
from robopercept.core.validate import as_array
from robopercept.filters import compiled
from robopercept.filters.gaussian import (
    GATED,
    OK,
    PD_FLOOR,
    REPAIRED,
    SINGULAR,
    SKIPPED_NONFINITE,
    UpdateResult,
    check_cov,
    check_prediction,
    ensure_pd,
    eye,
    spd_inverse,
)

__all__ = ["ExtendedKalmanFilter", "ekf_predict", "ekf_update"]

ArrayOrFn = np.ndarray | Callable[[np.ndarray], np.ndarray]


def ekf_predict(
    x: np.ndarray, P: np.ndarray, f: ArrayOrFn, F: ArrayOrFn, Q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``x' = f(x)``, ``P' = F P F^T + Q`` (symmetrised). ``f`` and ``F`` are callables of ``x``
    or the already evaluated arrays ``(D,)`` and ``(D, D)``; ``Q (D, D)`` is the process noise in
    state space. Positive definiteness is enforced at the next update."""
    Fx = F(x) if callable(F) else F
    if type(Fx) is not np.ndarray or type(Q) is not np.ndarray:
        Fx, Q = np.asarray(Fx, dtype=np.float64), np.asarray(Q, dtype=np.float64)  # lists (D30)
    n = P.shape[0]
    if Fx.shape != (n, n) or Q.shape != (n, n):
        raise ShapeError(f"F and Q: expected shape ({n}, {n}), got {Fx.shape} and {Q.shape}")
    xn = f(x) if callable(f) else f
    Pn = None
    if compiled.AVAILABLE and n <= compiled.MAX_DIM:
        # an array type the kernel was not compiled for falls through to numpy below
        try:  # not contextlib.suppress: its object costs 2 of the step's ~15 us
            Pn, ok = compiled.predict_cov_checked(xn, P, Fx, Q)
        except compiled.KernelTypeError:
            pass
        else:
            if ok:
                return xn, Pn
    if Pn is None:
        Pn = Fx.dot(P).dot(Fx.T)
        Pn += Q
        Pn += Pn.T
        Pn *= 0.5
    check_prediction(xn, Pn, Q)
    return xn, Pn


def ekf_update(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    h: ArrayOrFn,
    H: ArrayOrFn,
    R: np.ndarray,
    *,
    residual: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    add: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    gate: float | None = None,
) -> UpdateResult:
    """Update with ``z = h(x) + v``, ``v ~ N(0, R)`` (Joseph form, symmetrised, PD-checked).

    ``residual(z, z_hat)`` and ``add(x, dx)`` handle angles (defaults: subtraction, addition).
    ``gate`` rejects measurements whose NIS exceeds it (e.g. ``chi2.ppf(0.999, M)``).
    """
    # ndarray.dot rather than @ throughout: on the 2-6 dimensional arrays of one filter step the
    # matmul gufunc's dispatch costs twice the product itself (0.66 vs 0.31 us for 4 x 4)
    z = np.asarray(z, dtype=np.float64)
    m = z.shape[0]
    if not math.isfinite(sum(z.tolist())):
        return UpdateResult(
            x, P, np.full(m, np.nan), np.full((m, m), np.nan), np.nan, SKIPPED_NONFINITE
        )
    zh = h(x) if callable(h) else h
    Hx = H(x) if callable(H) else H
    if type(Hx) is not np.ndarray or type(R) is not np.ndarray or type(zh) is not np.ndarray:
        Hx, R, zh = (np.asarray(a, dtype=np.float64) for a in (Hx, R, zh))  # lists (D30)
    if zh.shape != (m,):
        raise ShapeError(f"h(x): expected shape ({m},) like z, got {zh.shape}")
    n = len(x)
    if Hx.shape != (m, n):
        raise ShapeError(f"H: expected shape ({m}, {n}), got {Hx.shape}")
    if R.shape != (m, m) or P.shape != (n, n):
        raise ShapeError(
            f"R and P: expected shapes ({m}, {m}) and ({n}, {n}), got {R.shape} and {P.shape}"
        )
    y = residual(z, zh) if residual else z - zh
    # (h(x) giving NaN/Inf is no update, said so (D3): the compiled step checks y itself)
    if compiled.AVAILABLE and n <= compiled.MAX_DIM and y.shape == (m,):
        try:
            xn, Pn, dx, S, nis, code = compiled.update_step(
                x, P, y, Hx, R, math.inf if gate is None else gate, PD_FLOOR
            )
        except compiled.KernelTypeError:
            pass  # an array type the kernel was not compiled for: numpy below
        else:
            if code == 0:
                return UpdateResult(add(x, dx) if add else xn, Pn, y, S, nis, OK)
            if code == 3:  # round-off made the posterior indefinite
                Pn, repaired = ensure_pd(Pn, PD_FLOOR)
                return UpdateResult(
                    add(x, dx) if add else xn, Pn, y, S, nis, REPAIRED if repaired else OK
                )
            return UpdateResult(x, P, y, S, nis, compiled.STATUS[code])
    if not math.isfinite(sum(y.tolist())):
        return UpdateResult(x, P, y, np.full((m, m), np.nan), np.nan, SKIPPED_NONFINITE)
    PHt = P.dot(Hx.T)
    S = Hx.dot(PHt)
    S += R
    S += S.T
    S *= 0.5
    Si = spd_inverse(S)
    if Si is None:
        return UpdateResult(x, P, y, S, np.nan, SINGULAR)
    Sy = Si.dot(y)
    nis = float(y.dot(Sy))
    if gate is not None and nis > gate:
        return UpdateResult(x, P, y, S, nis, GATED)
    K = PHt.dot(Si)
    dx = PHt.dot(Sy)
    xn = add(x, dx) if add else x + dx
    IKH = eye(len(x)) - K.dot(Hx)
    Pn = IKH.dot(P).dot(IKH.T)
    Pn += K.dot(R).dot(K.T)
    Pn, repaired = ensure_pd(Pn, PD_FLOOR)
    return UpdateResult(xn, Pn, y, S, nis, REPAIRED if repaired else OK)


class ExtendedKalmanFilter:
    """Stateful EKF over :func:`ekf_predict` / :func:`ekf_update`; counts update statuses."""

    def __init__(self, x: np.ndarray, P: np.ndarray) -> None:
        self.x = as_array(np.asarray(x, dtype=np.float64).reshape(-1), "x").copy()
        self.P = check_cov(P, "P", len(self.x))
        self.status: Counter[str] = Counter()
        self.last: UpdateResult | None = None

    def predict(self, f: ArrayOrFn, F: ArrayOrFn, Q: np.ndarray) -> None:
        self.x, self.P = ekf_predict(self.x, self.P, f, F, Q)

    def update(
        self, z: np.ndarray, h: ArrayOrFn, H: ArrayOrFn, R: np.ndarray, **kw: object
    ) -> UpdateResult:
        r = ekf_update(self.x, self.P, z, h, H, R, **kw)  # type: ignore[arg-type]
        self.status[r.status] += 1
        self.last = r
        if r.applied:
            self.x, self.P = r.x, r.P
        return r


__all__ += ["GATED", "OK", "REPAIRED", "SINGULAR", "SKIPPED_NONFINITE"]
