"""Batch least-squares SLAM (full smoothing) over a whole :class:`SlamLog`, known association.

All poses ``(T, 3)`` and landmarks ``(K, 2)`` are estimated jointly by Levenberg-Marquardt on
the sparse normal equations: odometry residuals ``x_{k+1} - f(x_k, u_k)`` whitened by the motion
model's state-space covariance, sightings whitened by the sensor noise, and a tight prior on the
start pose. It is the reference a filter is measured against on real data without ground truth
(Victoria Park), and a way to calibrate noise models from the residuals of the optimum.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from robopercept.core.errors import InvalidInputError
from robopercept.geometry.angles import wrap_angle
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.slam._common import Progress, screen
from robopercept.slam.models import OdometryMotionModel, RangeBearingModel
from robopercept.slam.result import SlamResult
from robopercept.types import Landmarks, Trajectory

__all__ = ["least_squares_slam"]

_PRIOR_SD = 1e-3  # m / rad on the start pose (fixes the gauge)
_VAR_FLOOR = (
    1e-6  # m², rad²: odometry is not better than 1 mm / 1 mrad, and zero increments stay invertible
)


def _odometry_blocks(
    X: np.ndarray, odo: np.ndarray, dt: np.ndarray, motion: OdometryMotionModel
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whitened odometry residuals ``(T-1, 3)`` and their Jacobian blocks ``(T-1, 3, 3)`` w.r.t.
    ``x_k`` and ``x_{k+1}``.

    The residual is expressed in the frame of the motion's heading ``h = theta_k + rot1``:
    ``(R(h)^T (p_{k+1} - p_k) - (trans, 0), theta_{k+1} - theta_k - rot1 - rot2)``. There its
    covariance depends on the control only (``rot1`` moves the end point sideways by ``trans
    rot1``, ``trans`` moves it forward), so the whitening is constant and Gauss-Newton exact.
    """
    r1, t, r2 = odo[:, 0], odo[:, 1], odo[:, 2]
    h = X[:-1, 2] + r1
    c, s = np.cos(h), np.sin(h)
    D = X[1:, :2] - X[:-1, :2]
    ex = c * D[:, 0] + s * D[:, 1]
    ey = -s * D[:, 0] + c * D[:, 1]
    e = np.column_stack([ex - t, ey, wrap_angle(X[1:, 2] - X[:-1, 2] - r1 - r2)])
    var = motion.noise_var(odo, dt)  # (rot1, trans, rot2)
    n = len(odo)
    V = np.zeros((n, 3, 3))  # d(local residual) / d(rot1, trans, rot2)
    V[:, 0, 1] = 1.0
    V[:, 1, 0] = t
    V[:, 2, 0] = V[:, 2, 2] = 1.0
    S = (V * var[:, None, :]) @ np.swapaxes(V, 1, 2) + _VAR_FLOOR * np.eye(3)
    Wi = np.linalg.inv(np.linalg.cholesky(S))
    Jk1 = np.zeros((n, 3, 3))
    Jk1[:, 0, 0], Jk1[:, 0, 1], Jk1[:, 1, 0], Jk1[:, 1, 1], Jk1[:, 2, 2] = c, s, -s, c, 1.0
    Jk = -Jk1
    Jk[:, 0, 2], Jk[:, 1, 2] = ey, -ex
    return np.einsum("nij,nj->ni", Wi, e), Wi @ Jk, Wi @ Jk1


def least_squares_slam(
    log: SlamLog,
    motion: OdometryMotionModel | None = None,
    sensor: RangeBearingModel | None = None,
    init: SlamResult | Trajectory | None = None,
    max_iter: int = 50,
    tol: float = 1e-6,
    ftol: float = 1e-6,
    landmark_cov: bool = True,
    progress: Progress = None,
) -> SlamResult:
    """Jointly optimal poses and landmarks (maximum a posteriori under Gaussian noise).

    ``init`` gives the starting poses (a filter's result or a trajectory on ``log``'s steps;
    default: dead reckoning); landmarks start at the mean of their sightings projected from
    those poses. Iterates until the largest update is below ``tol`` (m / rad) or the cost falls
    by less than ``ftol`` (relative) in an iteration. With
    ``landmark_cov`` the landmarks carry their marginal covariances from the information matrix.
    Counters: ``iterations``, ``rejected_steps`` (LM steps that raised the cost) and the
    screened sightings; ``meta["cost"]`` is half the sum of squared whitened residuals.
    """
    motion = motion or OdometryMotionModel()
    sensor = sensor or RangeBearingModel()
    counters: Counter[str] = Counter()
    ok = screen(log, counters)
    counters["unidentified_measurements"] += int(np.sum(ok & (log.meas_id < 0)))
    ok &= log.meas_id >= 0
    T = log.steps
    if init is None:
        X = log.dead_reckoning().poses.copy()
    else:
        tr = init.trajectory if isinstance(init, SlamResult) else init
        if tr.poses.shape != (T, 3):
            raise InvalidInputError(
                f"init: expected a trajectory of shape ({T}, 3) on the log's steps, got {tr.poses.shape}"
            )
        X = np.array(tr.poses, dtype=np.float64)
    ms, z = log.meas_step[ok], log.meas_z[ok]
    ids, li = np.unique(log.meas_id[ok], return_inverse=True)
    K = len(ids)
    pts, _ = sensor.inverse(X[ms], z)
    L = np.zeros((K, 2))
    np.add.at(L, li, pts)
    L /= np.bincount(li, minlength=K)[:, None]
    odo, dt = log.odometry, np.diff(log.stamp)
    sz = np.array([sensor.sigma_range, sensor.sigma_bearing])
    nP, n = 3 * T, 3 * T + 2 * K

    def residuals(X: np.ndarray, L: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        ro, Jk, Jk1 = _odometry_blocks(X, odo, dt, motion) if T > 1 else (np.zeros((0, 3)),) * 3
        rl = sensor.residual(z, sensor.predict(X[ms], L[li])) / sz
        rp = X[0] - log.start
        rp[2] = wrap_angle(rp[2])
        rp /= _PRIOR_SD
        return np.concatenate([rp, ro.ravel(), rl.ravel()]), (Jk, Jk1)

    # sparsity pattern (fixed): prior, odometry (3 x 6 blocks), sightings (2 x 5 blocks)
    k = np.arange(T - 1)
    ro_rows = 3 + 3 * k[:, None, None] + np.arange(3)[None, :, None]  # (T-1, 3, 1)
    oc_k = 3 * k[:, None, None] + np.arange(3)[None, None, :]
    m = np.arange(len(ms))
    rl_rows = 3 + 3 * (T - 1) + 2 * m[:, None, None] + np.arange(2)[None, :, None]
    lc_x = 3 * ms[:, None, None] + np.arange(3)[None, None, :]
    lc_l = nP + 2 * li[:, None, None] + np.arange(2)[None, None, :]
    rows = np.concatenate(
        [
            np.arange(3),
            np.broadcast_to(ro_rows, (T - 1, 3, 3)).ravel(),
            np.broadcast_to(ro_rows, (T - 1, 3, 3)).ravel(),
            np.broadcast_to(rl_rows, (len(ms), 2, 3)).ravel(),
            np.broadcast_to(rl_rows, (len(ms), 2, 2)).ravel(),
        ]
    )
    cols = np.concatenate(
        [
            np.arange(3),
            np.broadcast_to(oc_k, (T - 1, 3, 3)).ravel(),
            np.broadcast_to(oc_k + 3, (T - 1, 3, 3)).ravel(),
            np.broadcast_to(lc_x, (len(ms), 2, 3)).ravel(),
            np.broadcast_to(lc_l, (len(ms), 2, 2)).ravel(),
        ]
    )
    n_res = 3 + 3 * (T - 1) + 2 * len(ms)

    def jacobian(X: np.ndarray, L: np.ndarray, blocks: tuple[np.ndarray, ...]) -> sp.csr_matrix:
        Jk, Jk1 = blocks
        Hx, Hm = sensor.jacobians(X[ms], L[li])
        vals = np.concatenate(
            [
                np.full(3, 1.0 / _PRIOR_SD),
                Jk.ravel(),
                Jk1.ravel(),
                (-Hx / sz[None, :, None]).ravel(),
                (-Hm / sz[None, :, None]).ravel(),
            ]
        )
        return sp.csr_matrix((vals, (rows, cols)), shape=(n_res, n))

    r, blocks = residuals(X, L)
    cost = 0.5 * float(r @ r)
    lam = 1e-4
    it = 0
    for it in range(1, max_iter + 1):
        J = jacobian(X, L, blocks)
        A = (J.T @ J).tocsc()
        g = J.T @ r
        while True:
            D = sp.diags(lam * (A.diagonal() + 1e-9))
            dx = splu((A + D).tocsc()).solve(-g)
            Xn = X + dx[:nP].reshape(T, 3)
            Xn[:, 2] = wrap_angle(Xn[:, 2])
            Ln = L + dx[nP:].reshape(K, 2)
            rn, bn = residuals(Xn, Ln)
            cn = 0.5 * float(rn @ rn)
            if cn <= cost or lam > 1e8:
                break
            lam *= 10.0
            counters["rejected_steps"] += 1
        step = float(np.abs(dx).max())
        if cn > cost:  # no decrease even with heavy damping: converged as far as it goes
            break
        small_gain = cost - cn <= ftol * cost
        X, L, r, blocks, cost = Xn, Ln, rn, bn, cn
        lam = max(lam / 10.0, 1e-9)
        if progress:
            progress(it, max_iter)
        if step < tol or small_gain:
            break
    counters["iterations"] = it
    cov = None
    if landmark_cov and K:
        J = jacobian(X, L, blocks)
        lu = splu((J.T @ J).tocsc())
        E = np.zeros((n, 2 * K))
        E[nP + np.arange(2 * K), np.arange(2 * K)] = 1.0
        C = lu.solve(E)[nP:]
        j = np.arange(K)
        cov = C.reshape(K, 2, K, 2)[j, :, j, :]
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
    return SlamResult(
        "least-squares",
        Trajectory(log.stamp, X),
        Landmarks(ids, xy=L, cov=cov),
        dict(counters),
        meta={"cost": cost, "landmarks": K},
    )
