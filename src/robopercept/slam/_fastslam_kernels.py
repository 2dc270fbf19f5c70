"""Compiled FastSLAM kernels for the planar range-bearing model (``robopercept[fast]``).

Numpy evaluates FastSLAM over particle x sighting pairs as ~60 stacked 2x2 / 2x3 products
whose temporaries cost more than the arithmetic; these loops do the same algebra per pair with
no temporaries. :class:`robopercept.slam.fastslam.FastSlam` uses them when numba is installed
and the sensor is a :class:`~robopercept.slam.models.RangeBearingModel`; the numpy path gives the
same results to round-off (tested). The kernels are plain Python functions that
:func:`robopercept.core.jit.compiled` compiles on first use; this module is imported only when
numba is installed (its helpers are ``register_jitable``).
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable

__all__ = ["accumulate_proposal", "gated_innovations", "update_landmarks"]

_TWO_PI = 2.0 * math.pi
_LOG2PI = math.log(2.0 * math.pi)


@register_jitable
def _wrap(a: float) -> float:
    return math.pi - (math.pi - a) % _TWO_PI


@register_jitable
def _innovation(
    X: np.ndarray,
    m: int,
    mu: np.ndarray,
    Sg: np.ndarray,
    c: int,
    z: np.ndarray,
    k: int,
    R: np.ndarray,
) -> tuple[float, ...]:
    """Range-bearing innovation of landmark ``c`` in particle ``m`` against ``z[k]``.

    Returns ``H_m``'s entries ``a, b, e, f`` (``H_x = [[-a, -b, 0], [-e, -f, -1]]``), the
    entries of ``T = H_m Sg`` (``Sg H_m^T`` is its transpose: ``Sg`` is stored symmetric),
    ``Q = T H_m^T + R`` and the innovation ``y``.
    """
    dx, dy = mu[m, c, 0] - X[m, 0], mu[m, c, 1] - X[m, 1]
    q = max(dx * dx + dy * dy, 1e-18)
    r = math.sqrt(q)
    a, b, e, f = dx / r, dy / r, -dy / q, dx / q
    s00, s01, s10, s11 = Sg[m, c, 0, 0], Sg[m, c, 0, 1], Sg[m, c, 1, 0], Sg[m, c, 1, 1]
    t00, t01 = a * s00 + b * s10, a * s01 + b * s11
    t10, t11 = e * s00 + f * s10, e * s01 + f * s11
    q00 = t00 * a + t01 * b + R[0, 0]
    q01 = t00 * e + t01 * f + R[0, 1]
    q10 = t10 * a + t11 * b + R[1, 0]
    q11 = t10 * e + t11 * f + R[1, 1]
    y0 = z[k, 0] - math.hypot(dx, dy)
    y1 = _wrap(z[k, 1] - _wrap(math.atan2(dy, dx) - X[m, 2]))
    return a, b, e, f, t00, t01, t10, t11, q00, q01, q10, q11, y0, y1


@register_jitable
def _hch(
    C: np.ndarray, a: float, b: float, e: float, f: float
) -> tuple[float, float, float, float]:
    """``H C H^T`` for ``H = [[-a, -b, 0], [-e, -f, -1]]`` and a 3x3 ``C``."""
    # C h0 and C h1 (h0, h1: the rows of H)
    c0 = -a * C[0, 0] - b * C[0, 1]
    c1 = -a * C[1, 0] - b * C[1, 1]
    c2 = -a * C[2, 0] - b * C[2, 1]
    d0 = -e * C[0, 0] - f * C[0, 1] - C[0, 2]
    d1 = -e * C[1, 0] - f * C[1, 1] - C[1, 2]
    d2 = -e * C[2, 0] - f * C[2, 1] - C[2, 2]
    return (
        -a * c0 - b * c1,
        -a * d0 - b * d1,
        -e * c0 - f * c1 - c2,
        -e * d0 - f * d1 - d2,
    )


def gated_innovations(
    X: np.ndarray,
    P: np.ndarray,
    use_p: bool,
    Pc: np.ndarray,
    mu: np.ndarray,
    Sg: np.ndarray,
    cols: np.ndarray,
    z: np.ndarray,
    R: np.ndarray,
    gate: float,
    y: np.ndarray,
    Hx: np.ndarray,
    Qi: np.ndarray,
    logdet: np.ndarray,
    d2: np.ndarray,
    ldt: np.ndarray,
) -> None:
    """Innovations and gate statistics for every particle and sighting, in place.

    For particle ``m`` and sighting ``k`` of landmark column ``cols[k]`` with measurement
    ``z[k]``: the innovation, pose Jacobian, ``Q^-1`` and ``log det Q``, where
    ``Q = H_m Sg H_m^T + R``; the NIS ``d2`` is taken against ``H_x (P_m + Pc) H_x^T + Q`` (the
    particle's own pose covariance when ``use_p``, plus the belief spread ``Pc``) and ``ldt``
    is ``log det (H_x P_m H_x^T + Q)`` where ``d2 > gate`` (the only pairs that use it), else 0.
    Outputs are ``(M, K, ...)`` arrays filled in place.
    """
    M, K = X.shape[0], cols.shape[0]
    for m in range(M):
        for k in range(K):
            a, b, e, f, _, _, _, _, q00, q01, q10, q11, y0, y1 = _innovation(
                X, m, mu, Sg, cols[k], z, k, R
            )
            det = q00 * q11 - q01 * q10
            i00, i01, i10, i11 = q11 / det, -q01 / det, -q10 / det, q00 / det
            y[m, k, 0], y[m, k, 1] = y0, y1
            Hx[m, k, 0, 0], Hx[m, k, 0, 1], Hx[m, k, 0, 2] = -a, -b, 0.0
            Hx[m, k, 1, 0], Hx[m, k, 1, 1], Hx[m, k, 1, 2] = -e, -f, -1.0
            Qi[m, k, 0, 0], Qi[m, k, 0, 1], Qi[m, k, 1, 0], Qi[m, k, 1, 1] = i00, i01, i10, i11
            logdet[m, k] = math.log(det)
            # H_x C H_x^T with C = P_m (own) and C = P_m + Pc (the gate)
            o00 = o01 = o10 = o11 = 0.0
            if use_p:
                o00, o01, o10, o11 = _hch(P[m], a, b, e, f)
            g00, g01, g10, g11 = _hch(Pc, a, b, e, f)
            g00, g01, g10, g11 = g00 + o00, g01 + o01, g10 + o10, g11 + o11
            g00, g01, g10, g11 = g00 + q00, g01 + q01, g10 + q10, g11 + q11
            gd = g00 * g11 - g01 * g10
            nis = (y0 * (g11 * y0 - g01 * y1) + y1 * (-g10 * y0 + g00 * y1)) / gd
            d2[m, k] = nis
            ldt[m, k] = 0.0
            if not nis <= gate:
                ldt[m, k] = math.log((o00 + q00) * (o11 + q11) - (o01 + q01) * (o10 + q10))


def accumulate_proposal(
    y: np.ndarray,
    Hx: np.ndarray,
    Qi: np.ndarray,
    logdet: np.ndarray,
    inl: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    s: np.ndarray,
) -> None:
    """FastSLAM 2.0 proposal sums per particle over its inlier sightings, in place.

    ``A = sum H_x^T Q^-1 H_x (M, 3, 3)``, ``b = sum H_x^T Q^-1 y (M, 3)`` and ``s (M, 3)`` =
    (``sum y^T Q^-1 y``, ``sum log det Q``, count).
    """
    M, K = y.shape[0], y.shape[1]
    for m in range(M):
        for u in range(3):
            b[m, u] = 0.0
            for v in range(3):
                A[m, u, v] = 0.0
        s[m, 0] = s[m, 1] = s[m, 2] = 0.0
        for k in range(K):
            if not inl[m, k]:
                continue
            y0, y1 = y[m, k, 0], y[m, k, 1]
            i00, i01, i10, i11 = Qi[m, k, 0, 0], Qi[m, k, 0, 1], Qi[m, k, 1, 0], Qi[m, k, 1, 1]
            w0, w1 = i00 * y0 + i01 * y1, i10 * y0 + i11 * y1
            s[m, 0] += y0 * w0 + y1 * w1
            s[m, 1] += logdet[m, k]
            s[m, 2] += 1.0
            for u in range(3):
                h0, h1 = Hx[m, k, 0, u], Hx[m, k, 1, u]
                c0, c1 = h0 * i00 + h1 * i10, h0 * i01 + h1 * i11  # (H^T Q^-1)[u]
                b[m, u] += c0 * y0 + c1 * y1
                for v in range(3):
                    A[m, u, v] += c0 * Hx[m, k, 0, v] + c1 * Hx[m, k, 1, v]


def update_landmarks(
    X: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    z: np.ndarray,
    mu: np.ndarray,
    Sg: np.ndarray,
    R: np.ndarray,
    landmark_var: float,
    ll: np.ndarray,
) -> None:
    """EKF update (Joseph form) of landmarks at their particles' poses, in place.

    Landmark ``cols[i]`` of particle ``rows[i]`` with ``z[i]``, in ``mu (M, C, 2)`` /
    ``Sg (M, C, 2, 2)``; ``ll[i]`` gets the pair's log-likelihood.
    """
    for n in range(rows.shape[0]):
        m, c = rows[n], cols[n]
        s00, s01, s10, s11 = Sg[m, c, 0, 0], Sg[m, c, 0, 1], Sg[m, c, 1, 0], Sg[m, c, 1, 1]
        a, b, e, f, p00, p10, p01, p11, q00, q01, q10, q11, y0, y1 = _innovation(
            X, m, mu, Sg, c, z, n, R
        )  # p = Sg H_m^T = T^T
        det = q00 * q11 - q01 * q10
        i00, i01, i10, i11 = q11 / det, -q01 / det, -q10 / det, q00 / det
        k00, k01 = p00 * i00 + p01 * i10, p00 * i01 + p01 * i11
        k10, k11 = p10 * i00 + p11 * i10, p10 * i01 + p11 * i11
        mu[m, c, 0] += k00 * y0 + k01 * y1
        mu[m, c, 1] += k10 * y0 + k11 * y1
        # I - K H
        j00, j01 = 1.0 - (k00 * a + k01 * e), -(k00 * b + k01 * f)
        j10, j11 = -(k10 * a + k11 * e), 1.0 - (k10 * b + k11 * f)
        # (I - K H) Sg
        u00, u01 = j00 * s00 + j01 * s10, j00 * s01 + j01 * s11
        u10, u11 = j10 * s00 + j11 * s10, j10 * s01 + j11 * s11
        # K R
        v00, v01 = k00 * R[0, 0] + k01 * R[1, 0], k00 * R[0, 1] + k01 * R[1, 1]
        v10, v11 = k10 * R[0, 0] + k11 * R[1, 0], k10 * R[0, 1] + k11 * R[1, 1]
        n00 = u00 * j00 + u01 * j01 + v00 * k00 + v01 * k01 + landmark_var
        n01 = u00 * j10 + u01 * j11 + v00 * k10 + v01 * k11
        n10 = u10 * j00 + u11 * j01 + v10 * k00 + v11 * k01
        n11 = u10 * j10 + u11 * j11 + v10 * k10 + v11 * k11 + landmark_var
        Sg[m, c, 0, 0], Sg[m, c, 1, 1] = n00, n11
        Sg[m, c, 0, 1] = Sg[m, c, 1, 0] = 0.5 * (n01 + n10)
        ll[n] = -0.5 * (y0 * (i00 * y0 + i01 * y1) + y1 * (i10 * y0 + i11 * y1) + math.log(det))
        ll[n] -= _LOG2PI
