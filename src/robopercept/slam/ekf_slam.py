"""EKF-SLAM with the full joint pose-map covariance; known data association, or nearest-neighbour
association under the joint covariance."""

from __future__ import annotations

from collections import Counter

import numpy as np
from scipy.stats import chi2

from robopercept.core.errors import InvalidInputError
from robopercept.filters.ekf import ekf_update
from robopercept.filters.gaussian import ensure_pd, symmetrize
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.slam._common import (
    DelayedInit,
    GateStreak,
    Progress,
    count_gaps,
    initial_covariance,
    pose_add,
    screen,
)
from robopercept.slam.models import BearingOnlyModel, OdometryMotionModel, RangeBearingModel
from robopercept.slam.result import SlamResult
from robopercept.types import Landmarks, Trajectory

__all__ = ["ekf_slam"]


def ekf_slam(
    log: SlamLog,
    *,
    motion: OdometryMotionModel | None = None,
    sensor: RangeBearingModel | None = None,
    initial_cov: np.ndarray | None = None,
    gate_prob: float = 0.999,
    init_sightings: int = 3,
    init_tol: float = 0.3,
    bearing_only: bool = False,
    max_depth_sd: float = 0.1,
    known_association: bool = True,
    new_landmark_prob: float = 0.99999,
    progress: Progress = None,
) -> SlamResult:
    """EKF-SLAM: state ``(x, y, theta, m1x, m1y, ...)`` grown as landmarks are first seen.

    New landmarks are initialised from the inverse range-bearing model with their full
    cross-covariance to the pose and the rest of the map (``P_mX = G_x P_xX``), once
    ``init_sightings`` consecutive sightings agree within ``init_tol`` m (see :class:`DelayedInit`).
    With ``bearing_only`` the ranges are ignored: a landmark is initialised (delayed) once its
    rays from different poses intersect well enough that the depth standard deviation is at most
    ``max_depth_sd`` of the range (weighted least squares over the rays), and updates use
    :class:`BearingOnlyModel`. The prediction
    touches only the pose rows and columns (O(n)); updates use the Joseph form.

    Without ``known_association`` (range-bearing only) every sighting goes to the landmark
    with the smallest NIS under the joint covariance (``H P H^T + R``, so the pose's growing
    uncertainty widens the test before a loop closes), if that NIS passes the ``gate_prob``
    gate and no other sighting of the step took that landmark; a sighting whose smallest NIS
    exceeds the ``new_landmark_prob`` quantile starts a new landmark, one in between is
    ambiguous and dropped (``ambiguous_sightings``). ``meta["association"]`` then holds each
    sighting's landmark id (-1: not used).
    """
    motion = motion or OdometryMotionModel()
    sensor = sensor or RangeBearingModel()
    counters: Counter[str] = Counter()
    ok = screen(log, counters)
    if known_association:
        counters["unidentified_measurements"] += int(np.sum(log.meas_id < 0))
        use = ok & (log.meas_id >= 0)
    else:
        if bearing_only:
            raise InvalidInputError("ekf_slam: unknown association needs range-bearing sightings")
        use = ok
        init_sightings = 1
        labels = np.full(len(log.meas_id), -1, dtype=np.int64)
        new_gate = float(chi2.ppf(new_landmark_prob, 2))
    count_gaps(log, counters)
    streak = GateStreak()
    b = log.burst_bounds()
    x = log.start.copy()
    P = initial_covariance(initial_cov)
    slot: dict[int, int] = {}
    delayed = DelayedInit(init_sightings, init_tol)
    pending: dict[int, list[tuple[np.ndarray, float]]] = {}
    bo = BearingOnlyModel(sensor.sigma_bearing)
    gate = float(chi2.ppf(gate_prob, 1 if bearing_only else 2)) if gate_prob < 1 else None
    R = sensor.R
    T = log.steps
    poses, covs = np.empty((T, 3)), np.empty((T, 3, 3))
    nis: list[float] = []

    for k in range(T):
        if k:
            u = log.odometry[k - 1]
            dt = log.stamp[k] - log.stamp[k - 1]
            G, V = motion.jacobians(x[:3], u, dt)
            G, V = G[0], V[0]
            P[:3, :3] = G @ P[:3, :3] @ G.T + V @ motion.noise_cov(u, dt) @ V.T
            P[:3, 3:] = G @ P[:3, 3:]
            P[3:, :3] = P[:3, 3:].T
            P = symmetrize(P)
            x[:3] = motion.predict(x[:3], u)[0]
        taken: set[int] = set()
        for i in range(b[k], b[k + 1]):
            if not use[i]:
                continue
            z = log.meas_z[i]
            if known_association:
                lid = int(log.meas_id[i])
            else:
                lid = _nearest(x, P, z, slot, taken, sensor, gate, new_gate)
                if lid is None:
                    counters["ambiguous_sightings"] += 1
                    continue
                taken.add(lid)
                labels[i] = lid
            Rinit = R
            if lid not in slot and bearing_only:
                # delayed initialisation: collect rays until they intersect at a useful angle,
                # then start the landmark with a pseudo-range whose variance is the depth
                # uncertainty of that intersection
                rays = pending.setdefault(lid, [])
                rays.append((x[:3].copy(), z[1]))
                if len(rays) < 3:
                    continue
                pts, brg = np.array([r[0] for r in rays]), np.array([r[1] for r in rays])
                pt, C = bo.triangulate(pts, brg)
                rng_ = float(np.hypot(*(pt - x[:2]))) if np.all(np.isfinite(pt)) else np.inf
                sd = float(np.sqrt(np.max(np.linalg.eigvalsh(C)))) if np.isfinite(rng_) else np.inf
                if not (np.isfinite(rng_) and sd <= max_depth_sd * rng_):
                    if len(rays) > 200:
                        rays.pop(0)
                    continue
                del pending[lid]
                z = np.array([rng_, z[1]])
                Rinit = np.diag([sd**2, bo.sigma_bearing**2])
            if lid not in slot:
                m, Jz = sensor.inverse(x[:3], z)
                if not bearing_only and not delayed.offer(lid, m[0]):
                    continue
                a = x[2] + z[1]
                Gx = np.array([[1.0, 0.0, -z[0] * np.sin(a)], [0.0, 1.0, z[0] * np.cos(a)]])
                n = len(x)
                PmX = Gx @ P[:3, :]
                Pmm = Gx @ P[:3, :3] @ Gx.T + Jz[0] @ Rinit @ Jz[0].T
                P = np.block([[P, PmX.T], [PmX, Pmm]])
                x = np.concatenate([x, m[0]])
                slot[lid] = n
                counters["landmarks_initialised"] += 1
                continue
            j = slot[lid]
            mm = bo if bearing_only else sensor
            zh = mm.predict(x[:3], x[j : j + 2])[0]
            Hx, Hm = mm.jacobians(x[:3], x[j : j + 2])
            H = np.zeros((mm.dim, len(x)))
            H[:, :3], H[:, j : j + 2] = Hx[0], Hm[0]
            r = ekf_update(
                x,
                P,
                z[1:] if bearing_only else z,
                zh,
                H,
                mm.R,
                residual=mm.residual,
                add=pose_add,
                gate=None if streak.force(lid) or not known_association else gate,
            )
            streak.record(lid, r.status == "gated")
            counters[f"update_{r.status}"] += 1
            if r.applied:
                x, P = r.x, r.P
                nis.append(r.nis)
        poses[k], covs[k] = x[:3], P[:3, :3]
        if progress and k % 500 == 0:
            progress(k, T)
    counters["sightings_held_for_init"] = delayed.held
    P, rep = ensure_pd(P)
    counters["final_cov_repaired"] = int(rep)
    ids = np.array(sorted(slot, key=slot.get), dtype=np.int64)  # type: ignore[arg-type]
    idx = np.array([slot[i] for i in ids], dtype=np.int64)
    lm = Landmarks(
        ids,
        xy=np.stack([x[idx], x[idx + 1]], axis=1) if len(ids) else np.zeros((0, 2)),
        cov=np.stack([P[j : j + 2, j : j + 2] for j in idx]) if len(ids) else None,
    )
    counters["gate_overridden"] = streak.overridden
    traj = Trajectory(log.stamp, poses, cov=covs)
    meta = {"state_dim": len(x), "known_association": known_association}
    if not known_association:
        meta["association"] = labels
    return SlamResult("ekf-slam", traj, lm, dict(counters), np.array(nis), meta=meta)


def _nearest(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    slot: dict[int, int],
    taken: set[int],
    sensor: RangeBearingModel,
    gate: float | None,
    new_gate: float,
) -> int | None:
    """Nearest-neighbour landmark id for sighting ``z`` under the joint covariance, a new id, or
    None when the sighting is ambiguous (between the association gate and the new-landmark
    quantile)."""
    if not slot:
        return 0
    ids = np.fromiter(slot.keys(), dtype=np.int64, count=len(slot))
    j = np.fromiter(slot.values(), dtype=np.int64, count=len(slot))
    jj = j[:, None] + np.arange(2)  # (L, 2) state indices of each landmark
    L = x[jj]
    Hx, Hm = sensor.jacobians(np.broadcast_to(x[:3], (len(j), 3)), L)
    Pxm = np.swapaxes(P[:3][:, jj], 0, 1)  # (L, 3, 2)
    Pmm = P[jj[:, :, None], jj[:, None, :]]  # (L, 2, 2)
    A = Hx @ Pxm @ np.swapaxes(Hm, 1, 2)
    S = Hx @ P[:3, :3] @ np.swapaxes(Hx, 1, 2) + A + np.swapaxes(A, 1, 2)
    S = S + Hm @ Pmm @ np.swapaxes(Hm, 1, 2) + sensor.R
    y = sensor.residual(np.broadcast_to(z, (len(j), 2)), sensor.predict(x[:3], L))
    d2 = np.einsum("li,li->l", y, np.linalg.solve(S, y[..., None])[..., 0])
    if taken:
        d2[np.isin(ids, list(taken))] = np.inf
    best = int(np.argmin(d2))
    if d2[best] <= (gate if gate is not None else new_gate):
        return int(ids[best])
    if d2[best] > new_gate:
        return int(ids.max()) + 1
    return None
