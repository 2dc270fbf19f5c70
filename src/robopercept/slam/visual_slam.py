"""Visual SLAM over a :class:`VisualLog`.

Visual SLAM over a :class:`VisualLog`: EKF-SLAM or FastSLAM 2.0 with 3-D point landmarks
observed in pixels from a camera on a planar robot (the camera's height and tilt are the fixed
mount ``robot_T_camera``).

Both estimators run the one per-step loop of ``slam/`` (:func:`~robopercept.slam._driver.drive`):
predict with the odometry, associate the frame's sightings through
:class:`~robopercept.slam.track_association.TrackAssociation` (tracker ids, with fragments merged
and switched ids split), update the mapped landmarks with the pixel model
(:class:`~robopercept.slam.models.PinholePixelModel`), then start the landmarks whose rays now
intersect well (delayed bearing-only initialisation). EKF-SLAM's inverse-depth sightings carry
the second-order term in the inverse depth in their noise
(:meth:`~robopercept.slam.models.InverseDepthPixelModel.rho_curvature_cov`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.filters.gaussian import ensure_pd, symmetrize
from robopercept.slam._common import (
    Progress,
    circular_mean_pose,
    initial_covariance,
    pose_add,
    predict_pose_block,
)
from robopercept.slam._driver import drive
from robopercept.slam.fastslam import FastSlam
from robopercept.slam.models import InverseDepthPixelModel, OdometryMotionModel, PinholePixelModel
from robopercept.slam.result import SlamResult
from robopercept.slam.track_association import AssociationConfig, TrackAssociation
from robopercept.slam.visual_log import VisualLog
from robopercept.types import Landmarks, ParticleSet, Trajectory

__all__ = ["METHODS", "visual_slam"]

METHODS = ("ekf-slam", "fastslam2")


def _nis(y: np.ndarray, S: np.ndarray) -> np.ndarray:
    return np.einsum("ki,ki->k", y, np.linalg.solve(S, y[..., None])[..., 0])


def _finite(
    lids: list[int], landmark: Callable[[int], tuple[np.ndarray, np.ndarray]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ids, xyz ``(L, 3)`` and PD covariances of the landmarks with a finite position."""
    ids, xyz, cov = [], [], []
    for lid in lids:
        m, C = landmark(lid)
        if np.all(np.isfinite(m)) and np.all(np.isfinite(C)):
            ids.append(lid)
            xyz.append(m)
            cov.append(ensure_pd(C)[0])
    if not ids:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros((0, 3, 3))
    return np.array(ids, dtype=np.int64), np.array(xyz), np.array(cov)


class _EkfMap:
    """EKF-SLAM map over inverse-depth and xyz landmarks.

    Joint Gaussian over the pose and every landmark: ``(x, y, theta)`` then, per landmark,
    6 inverse-depth parameters until its depth is well known, 3 world coordinates after.
    """

    def __init__(
        self,
        start: np.ndarray,
        P0: np.ndarray,
        motion: OdometryMotionModel,
        model: PinholePixelModel,
        convert_at: float,
    ) -> None:
        self.x, self.P = np.asarray(start, dtype=np.float64).copy(), P0.copy()
        self.motion, self.model = motion, model
        self.idp = InverseDepthPixelModel(model.camera, model.robot_T_camera, model.sigma_px)
        self.convert_at = convert_at
        self.slot: dict[int, tuple[int, int]] = {}  # landmark -> (state index, 3 or 6)
        self.nis_log: list[float] = []
        self.counters: Counter[str] = Counter()

    def predict(self, u: np.ndarray, dt: float) -> None:
        self.x, self.P = predict_pose_block(self.x, self.P, self.motion, u, dt)

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x[:3].copy(), self.P[:3, :3].copy()

    def _h(self, lid: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Predicted pixel, ``H_x (2, 3)``, ``H_m (2, d)`` and the state indices of ``lid``."""
        j, d = self.slot[lid]
        mdl = self.model if d == 3 else self.idp
        m = self.x[j : j + d]
        Hx, Hm = mdl.jacobians(self.x[:3], m)
        return mdl.predict(self.x[:3], m)[0], Hx[0], Hm[0], np.arange(j, j + d)

    def _R(self, lid: int, Hm: np.ndarray) -> np.ndarray:
        """The pixel noise of ``lid`` ``(2, 2)`` px^2.

        In inverse-depth form plus the second-order term in ``rho``
        (:meth:`InverseDepthPixelModel.rho_curvature_cov`): without it, sightings taken while
        moving along a ray of unknown depth made landmarks confidently wrong and dragged the
        pose (measured: seed 1 of the office fly-through diverged, NEES 12.7).
        """
        j, d = self.slot[lid]
        if d == 3:
            return self.model.R
        jj = slice(j, j + 6)
        return self.idp.landmark_noise(self.x[:3], self.x[jj], self.P[jj, jj], Hm[None])[0]

    def _visible(self, lid: int) -> bool:
        j, d = self.slot[lid]
        m = self.x[j : j + d]
        if d == 3:
            return bool(self.model.depth(self.x[:3], m)[0] > 0.2)
        return bool(self.idp.in_front(self.x[:3], m)[0] and self.idp.depth(self.x[:3], m)[0] > 0.2)

    def nis(self, lids: np.ndarray, uv: np.ndarray) -> np.ndarray:
        out = np.full(len(lids), np.inf)
        P = self.P
        for n, lid in enumerate(lids):
            if not self._visible(int(lid)):
                continue
            zh, Hx, Hm, jj = self._h(int(lid))
            A = Hx @ P[:3, jj] @ Hm.T
            S = (
                Hx @ P[:3, :3] @ Hx.T
                + A
                + A.T
                + Hm @ P[np.ix_(jj, jj)] @ Hm.T
                + self._R(int(lid), Hm)
            )
            y = np.asarray(uv, dtype=np.float64) - zh
            if np.all(np.isfinite(y)):
                out[n] = float(y @ np.linalg.solve(S, y))
        return out

    def landmark(self, lid: int) -> tuple[np.ndarray, np.ndarray]:
        j, d = self.slot[lid]
        m, Pm = self.x[j : j + d], self.P[j : j + d, j : j + d]
        if d == 3:
            return m.copy(), Pm.copy()
        p, J = self.idp.to_xyz(m)
        return p[0], J[0] @ Pm @ J[0].T

    def update(self, lids: list[int], uv: list[np.ndarray]) -> None:
        """One stacked EKF update of the frame's sightings (Joseph form)."""
        if not lids:
            return
        n, K = len(self.x), len(lids)
        H = np.zeros((2 * K, n))
        zh = np.empty(2 * K)
        R = np.zeros((2 * K, 2 * K))
        for r, lid in enumerate(lids):
            zh[2 * r : 2 * r + 2], Hx, Hm, jj = self._h(lid)
            H[2 * r : 2 * r + 2, :3] = Hx
            H[2 * r : 2 * r + 2, jj] = Hm
            R[2 * r : 2 * r + 2, 2 * r : 2 * r + 2] = self._R(lid, Hm)
        z = np.concatenate(uv)
        if not np.all(np.isfinite(zh)):
            self.counters["update_skipped_nonfinite"] += 1
            return
        P = self.P
        PHt = P @ H.T
        S = H @ PHt + R
        K_ = np.linalg.solve(S, PHt.T).T
        y = z - zh
        self.x = pose_add(self.x + 0.0, K_ @ y)
        IKH = np.eye(n) - K_ @ H
        self.P = symmetrize(IKH @ P @ IKH.T + K_ @ R @ K_.T)
        self.nis_log.append(float(y @ np.linalg.solve(S, y)) / K)
        self.counters["updates"] += 1
        for lid in lids:
            self._maybe_convert(lid)

    def _maybe_convert(self, lid: int) -> None:
        """Inverse depth -> xyz once the depth is well known (sd(rho) <= convert_at * rho)."""
        j, d = self.slot[lid]
        if d != 6:
            return
        rho, var = self.x[j + 5], self.P[j + 5, j + 5]
        if not rho > 0 or np.sqrt(var) > self.convert_at * rho:
            return
        p, J = self.idp.to_xyz(self.x[j : j + 6])
        n = len(self.x)
        T = np.eye(n)
        T = np.delete(T, np.arange(j + 3, j + 6), axis=0)
        T[j : j + 3, j : j + 6] = J[0]
        self.x = np.concatenate([self.x[:j], p[0], self.x[j + 6 :]])
        self.P = symmetrize(T @ self.P @ T.T)
        self.slot[lid] = (j, 3)
        for key, (jj, dd) in self.slot.items():
            if jj > j:
                self.slot[key] = (jj - 3, dd)
        self.counters["converted_to_xyz"] += 1

    def start(self, lid: int, uv: np.ndarray, rho: float, sd_rho: float) -> None:
        """A new inverse-depth landmark from one sighting, correlated with the pose."""
        y, Jx, Ju = self.idp.initial(self.x[:3], uv, rho)
        Q = Ju[0] @ self.model.R @ Ju[0].T
        Q[5, 5] = sd_rho**2
        P = self.P
        PmX = Jx[0] @ P[:3, :]
        Pmm = Jx[0] @ P[:3, :3] @ Jx[0].T + Q
        self.slot[lid] = (len(self.x), 6)
        self.P = symmetrize(np.block([[P, PmX.T], [PmX, Pmm]]))
        self.x = np.concatenate([self.x, y[0]])

    def end_step(self) -> None:
        pass

    def landmarks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ids, xyz ``(L, 3)`` and covariances of the landmarks with a finite position."""
        return _finite(sorted(self.slot), self.landmark)


class _FastSlamMap:
    """FastSLAM 2.0 over inverse-depth landmarks.

    FastSLAM 2.0 particles (:class:`FastSlam`), each with one 6-D inverse-depth EKF per
    landmark: given a particle's path, a landmark's depth is exactly as uncertain as its
    pixels say, and the inverse-depth model stays linear enough on the way.
    """

    def __init__(
        self,
        start: np.ndarray,
        P0: np.ndarray,
        motion: OdometryMotionModel,
        model: PinholePixelModel,
        n_particles: int,
        rng: np.random.Generator,
        landmark_var: float,
    ) -> None:
        self.idp = InverseDepthPixelModel(model.camera, model.robot_T_camera, model.sigma_px)
        self.fs = FastSlam(
            start, n_particles, 2, motion, self.idp, rng, capacity=32, initial_cov=P0
        )
        self.fs.landmark_var = landmark_var
        self.fs.gate = np.inf  # the association gates, on the whole belief
        self.model = model
        self.counters: Counter[str] = Counter()

    def predict(self, u: np.ndarray, dt: float) -> None:
        self.fs.predict(u, dt)

    def _poses(self) -> np.ndarray:
        fs = self.fs
        return fs._Xhat if fs._Xhat is not None else fs.X

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        fs = self.fs
        x, P = circular_mean_pose(self._poses(), np.exp(fs.lw))
        if fs._Xhat is not None and fs._Pm is not None:
            P = P + np.einsum("m,mij->ij", np.exp(fs.lw), fs._Pm)
        return x, P

    def nis(self, lids: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """NIS of a pixel against landmarks over the particle mixture.

        Moment-matched NIS over the particle mixture (each particle's predicted pose
        uncertainty and landmark covariance, plus the spread of the particles' predictions).
        """
        fs = self.fs
        K, M = len(lids), fs.M
        if K == 0:
            return np.zeros(0)
        cols = np.asarray(lids, dtype=np.int64)
        Xr = np.repeat(self._poses(), K, axis=0)
        mu = fs.mu[:, cols].reshape(-1, 6)
        Sg = fs.Sg[:, cols].reshape(-1, 6, 6)
        zh = self.idp.predict(Xr, mu)
        Hx, Hm = self.idp.jacobians(Xr, mu)
        S = Hm @ Sg @ np.swapaxes(Hm, 1, 2) + self.idp.R
        if fs._Xhat is not None and fs._Pm is not None:
            S = S + Hx @ np.repeat(fs._Pm, K, axis=0) @ np.swapaxes(Hx, 1, 2)
        w = np.exp(fs.lw)
        y = (np.asarray(uv, dtype=np.float64) - zh).reshape(M, K, 2)
        front = self.idp.in_front(Xr, mu) & (self.idp.depth(Xr, mu) > 0.2)
        ok = np.isfinite(y).all(axis=(0, 2)) & (w @ front.reshape(M, K) > 0.5)
        y = np.nan_to_num(y, nan=0.0)
        yb = np.einsum("m,mki->ki", w, y)
        d = y - yb
        Sb = np.einsum("m,mkij->kij", w, S.reshape(M, K, 2, 2)) + np.einsum(
            "m,mki,mkj->kij", w, d, d
        )
        return np.where(ok, _nis(yb, Sb), np.inf)

    def _xyz(self, col: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per particle xyz ``(M, 3)``, covariance ``(M, 3, 3)`` and finite mask of ``col``."""
        fs = self.fs
        p, J = self.idp.to_xyz(fs.mu[:, col])
        ok = np.isfinite(p).all(axis=1)
        C = J @ fs.Sg[:, col] @ np.swapaxes(J, 1, 2)
        return p, C, ok

    def landmark(self, lid: int) -> tuple[np.ndarray, np.ndarray]:
        p, C, ok = self._xyz(lid)
        w = np.exp(self.fs.lw)
        if w[ok].sum() < 0.5:
            return np.full(3, np.nan), np.full((3, 3), np.inf)
        w = np.where(ok, w, 0.0) / w[ok].sum()
        p = np.where(ok[:, None], p, 0.0)
        C = np.where(ok[:, None, None], C, 0.0)
        m = w @ p
        d = p - m
        return m, np.einsum("m,mij->ij", w, C) + np.einsum("m,mi,mj->ij", w * ok, d, d)

    def update(self, lids: list[int], uv: list[np.ndarray]) -> None:
        if lids:
            self.fs.observe_known(
                np.array(lids, dtype=np.int64), np.array(uv), np.zeros(len(lids), dtype=bool)
            )

    def start(self, lid: int, uv: np.ndarray, rho: float, sd_rho: float) -> None:
        """Per particle, an inverse-depth landmark from the particle's own (sampled) pose."""
        fs = self.fs
        fs._sample_if_pending()
        y, _, Ju = self.idp.initial(fs.X, uv, rho)
        S = Ju @ self.idp.R @ np.swapaxes(Ju, 1, 2)
        S[:, 5, 5] = sd_rho**2
        fs.set_landmark(lid, y, S)

    def end_step(self) -> None:
        self.fs.end_step()
        self.fs.maybe_resample(0.5, "systematic")

    def landmarks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ids, xyz ``(L, 3)`` and covariances of the landmarks every particle has."""
        return _finite([int(c) for c in np.flatnonzero(self.fs.has.all(axis=0))], self.landmark)


class _VisualStep:
    """The per-step filter :func:`drive` runs: association, then the estimator's updates."""

    def __init__(
        self, log: VisualLog, est: _EkfMap | _FastSlamMap, assoc: TrackAssociation
    ) -> None:
        self.log, self.est, self.assoc = log, est, assoc

    def predict(self, u: np.ndarray, dt: float) -> None:
        self.est.predict(u, dt)

    def update(self, k: int, sightings: np.ndarray) -> None:
        log = self.log
        if len(sightings):
            h = log.box_height[sightings]  # type: ignore[index]
            updates, starts = self.assoc.frame(
                k,
                self.est,
                sightings,
                log.track[sightings],
                log.cls[sightings],
                log.uv[sightings],
                h,
            )
            self.est.update([u[0] for u in updates], [u[1] for u in updates])
            for lid, uv, rho, sd in starts:
                self.est.start(lid, uv, rho, sd)  # type: ignore[arg-type]
            if updates:
                lab = self.assoc.labels[sightings]
                used = lab >= 0
                self.assoc.learn_sizes(self.est, lab[used], h[used])
        self.est.end_step()

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        return self.est.estimate()


def visual_slam(
    log: VisualLog,
    *,
    method: str = "ekf-slam",
    motion: OdometryMotionModel | None = None,
    sigma_px: float = 1.5,
    association: AssociationConfig | None = None,
    n_particles: int = 100,
    landmark_var: float = 0.0,
    convert_at: float = 0.1,
    initial_cov: np.ndarray | None = None,
    seed: int = 0,
    progress: Progress = None,
) -> SlamResult:
    """Estimate the camera-carrying robot's path and the 3-D landmark map from ``log``.

    ``method`` is ``ekf-slam`` or ``fastslam2`` (``n_particles``); ``motion`` defaults to the
    odometry noise the log declares (``meta["odometry_alpha"]``), else
    :class:`OdometryMotionModel`'s defaults; ``sigma_px`` is the box
    centre's standard deviation per axis (px). The result's trajectory is the per-step filtered
    planar pose with covariance; its landmarks are 3-D (``xyz``, ``cov (L, 3, 3)``), with
    ``data["sightings"]`` and ``data["tracks"]`` (how many ids were merged into each).
    ``meta["association"]`` holds the landmark each sighting updated (-1: none) and
    ``meta["events"]`` every merge, split and initialisation ``(frame, kind, track, landmark)``.
    """
    if method not in METHODS:
        raise InvalidInputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if not sigma_px > 0:
        raise InvalidInputError(f"sigma_px: expected > 0 px, got {sigma_px}")
    if motion is None:
        alpha = log.meta.get("odometry_alpha")
        motion = OdometryMotionModel(tuple(alpha)) if alpha is not None else OdometryMotionModel()  # type: ignore[arg-type]
    model = PinholePixelModel(log.camera, log.robot_T_camera, sigma_px)
    P0 = initial_covariance(initial_cov)
    if method == "ekf-slam":
        est: _EkfMap | _FastSlamMap = _EkfMap(log.start, P0, motion, model, convert_at)
    else:
        est = _FastSlamMap(log.start, P0, motion, model, n_particles, make_rng(seed), landmark_var)
    assoc = TrackAssociation(model, len(log.step), association)
    ok = np.isfinite(log.uv).all(axis=1)
    counters: Counter[str] = Counter({"nonfinite_sightings": int((~ok).sum())})
    poses, covs = drive(log, _VisualStep(log, est, assoc), ok, progress=progress, every=100)  # type: ignore[arg-type]
    ids, xyz, cov = est.landmarks()
    labels = assoc.labels
    n_sight = np.array([int(np.sum(labels == i)) for i in ids], dtype=np.int64)
    joined: dict[int, set[int]] = {}
    for _, kind, t, lid in assoc.events:
        if kind in ("initialised", "merged"):
            joined.setdefault(lid, set()).add(t)
    n_tracks = np.array([len(joined.get(int(i), ())) for i in ids], dtype=np.int64)
    lm = Landmarks(ids, xyz=xyz, cov=cov, data={"sightings": n_sight, "tracks": n_tracks})
    counters.update(assoc.counters)
    counters.update(est.counters)
    if isinstance(est, _FastSlamMap):
        counters.update(est.fs.counters)
    nis = np.array(est.nis_log) if isinstance(est, _EkfMap) else np.zeros(0)
    return SlamResult(
        method,
        Trajectory(log.stamp, poses, cov=covs),
        lm,
        dict(counters),
        nis,
        meta={"association": labels, "events": list(assoc.events), "sigma_px": sigma_px},
        particles=ParticleSet(est.fs.X.copy(), est.fs.lw.copy())
        if isinstance(est, _FastSlamMap)
        else None,
    )
