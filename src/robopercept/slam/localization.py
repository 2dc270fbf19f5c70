"""Localization in a known landmark map: EKF localization and Monte Carlo localization."""

from __future__ import annotations

from collections import Counter

import numpy as np
from scipy.stats import chi2

from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.filters.ekf import ekf_predict, ekf_update
from robopercept.filters.particle import effective_sample_size, pf_update, resample, roughen
from robopercept.geometry.angles import wrap_angle
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.slam._common import (
    GateStreak,
    Progress,
    circular_mean_pose,
    count_gaps,
    initial_covariance,
    known_map,
    pose_add,
    screen,
)
from robopercept.slam.models import OdometryMotionModel, RangeBearingModel
from robopercept.slam.result import SlamResult
from robopercept.types import Landmarks, Trajectory

__all__ = ["ekf_localization", "monte_carlo_localization"]


def _map_index(log: SlamLog, landmarks: Landmarks, counters: Counter[str]) -> np.ndarray:
    """Row of each sighting's landmark in the map, -1 for unidentified or unknown ids."""
    pos = {int(i): k for k, i in enumerate(landmarks.ids)}
    col = np.array([pos.get(int(i), -1) for i in log.meas_id], dtype=np.int64)
    counters["unidentified_measurements"] += int(np.sum(log.meas_id < 0))
    counters["unknown_landmark_ids"] += int(np.sum((log.meas_id >= 0) & (col < 0)))
    return col


def ekf_localization(
    log: SlamLog,
    *,
    motion: OdometryMotionModel | None = None,
    sensor: RangeBearingModel | None = None,
    landmarks: Landmarks | None = None,
    initial_cov: np.ndarray | None = None,
    gate_prob: float = 0.999,
    progress: Progress = None,
) -> SlamResult:
    """EKF localization with known data association in a known map (default: the log's truth).

    Landmark position uncertainty (``landmarks.cov``) is added to the measurement noise.
    Sightings with NIS beyond the ``gate_prob`` chi-square quantile are rejected and counted.
    """
    lm = known_map(log, landmarks, "ekf_localization")
    motion = motion or OdometryMotionModel()
    sensor = sensor or RangeBearingModel()
    counters: Counter[str] = Counter()
    ok = screen(log, counters)
    col = _map_index(log, lm, counters)
    use = ok & (col >= 0)
    count_gaps(log, counters)
    b = log.burst_bounds()
    x = log.start.copy()
    P = initial_covariance(initial_cov)
    gate = float(chi2.ppf(gate_prob, 2)) if gate_prob < 1 else None
    streak = GateStreak()
    T = log.steps
    poses, covs = np.empty((T, 3)), np.empty((T, 3, 3))
    nis: list[float] = []
    lcov = lm.cov if lm.cov is not None else np.zeros((len(lm), 2, 2))
    R = sensor.R

    for k in range(T):
        if k:
            u = log.odometry[k - 1]
            dt = log.stamp[k] - log.stamp[k - 1]
            G, V = motion.jacobians(x, u, dt)
            x, P = ekf_predict(
                x, P, motion.predict(x, u)[0], G[0], V[0] @ motion.noise_cov(u, dt) @ V[0].T
            )
        for i in range(b[k], b[k + 1]):
            if not use[i]:
                continue
            m = lm.pos[col[i]]
            zh = sensor.predict(x, m)[0]
            Hx, Hm = sensor.jacobians(x, m)
            Ri = R + Hm[0] @ lcov[col[i]] @ Hm[0].T
            r = ekf_update(
                x,
                P,
                log.meas_z[i],
                zh,
                Hx[0],
                Ri,
                residual=sensor.residual,
                add=pose_add,
                gate=None if streak.force(int(col[i])) else gate,
            )
            streak.record(int(col[i]), r.status == "gated")
            counters[f"update_{r.status}"] += 1
            if r.applied:
                x, P = r.x, r.P
                nis.append(r.nis)
        poses[k], covs[k] = x, P
        if progress and k % 500 == 0:
            progress(k, T)
    counters["gate_overridden"] = streak.overridden
    traj = Trajectory(log.stamp, poses, cov=covs)
    return SlamResult("ekf-loc", traj, lm, dict(counters), np.array(nis))


def monte_carlo_localization(
    log: SlamLog,
    *,
    motion: OdometryMotionModel | None = None,
    sensor: RangeBearingModel | None = None,
    landmarks: Landmarks | None = None,
    n_particles: int = 1000,
    initial_cov: np.ndarray | None = None,
    outlier_prob: float = 0.05,
    ess_threshold: float = 0.5,
    roughening: float = 0.5,
    resample_method: str = "systematic",
    seed: int = 0,
    progress: Progress = None,
) -> SlamResult:
    """MCL with a likelihood mixture (Gaussian + ``outlier_prob`` uniform over the sensor range),
    resampling when ESS drops below ``ess_threshold * n_particles``. All sightings of one step are
    scored jointly, vectorised over particles and sightings.

    After each resampling the copies are jittered (Gordon roughening, ``roughening`` x the
    cloud's extent x N^(-1/3)). Without it the cloud collapses on precise sightings: on MRCLAM
    Dataset1 (500 particles) the mean NEES was 86 to 4e6 over the five robots, with 0.5 it is
    2.7-34 and the ATE drops on four of them (Robot1 0.133 -> 0.115 m); 0.7 and more widen the
    cloud past the truth and cost accuracy."""
    lm = known_map(log, landmarks, "monte_carlo_localization")
    if n_particles < 1:
        raise InvalidInputError(f"n_particles: expected >= 1, got {n_particles}")
    motion = motion or OdometryMotionModel()
    sensor = sensor or RangeBearingModel()
    rng = make_rng(seed)
    counters: Counter[str] = Counter()
    ok = screen(log, counters)
    col = _map_index(log, lm, counters)
    use = ok & (col >= 0)
    count_gaps(log, counters)
    b = log.burst_bounds()
    X = rng.multivariate_normal(
        log.start, initial_covariance(initial_cov), size=n_particles, method="eigh"
    )
    lw = np.full(n_particles, -np.log(n_particles))
    sr, sb = sensor.sigma_range, sensor.sigma_bearing
    zmax = float(np.nanmax(log.meas_z[:, 0])) if len(log.meas_z) else 10.0
    log_out = np.log(outlier_prob / (zmax * 2 * np.pi)) if outlier_prob > 0 else -np.inf
    log_in = np.log1p(-outlier_prob) - np.log(2 * np.pi * sr * sb)
    T = log.steps
    poses, covs = np.empty((T, 3)), np.empty((T, 3, 3))
    for k in range(T):
        if k:
            X = motion.sample(X, log.odometry[k - 1], log.stamp[k] - log.stamp[k - 1], rng)
        sel = np.flatnonzero(use[b[k] : b[k + 1]]) + b[k]
        if len(sel):
            m = lm.pos[col[sel]]  # (K, 2)
            d = m[None] - X[:, None, :2]  # (M, K, 2)
            rh = np.hypot(d[..., 0], d[..., 1])
            bh = np.arctan2(d[..., 1], d[..., 0]) - X[:, 2:3]
            er = (log.meas_z[sel, 0][None] - rh) / sr
            eb = wrap_angle(log.meas_z[sel, 1][None] - bh) / sb
            g = log_in - 0.5 * (er * er + eb * eb)
            ll = np.logaddexp(g, log_out).sum(axis=1)
            lw, st = pf_update(lw, ll)
            counters[f"update_{st}"] += 1
            if effective_sample_size(lw) < ess_threshold * n_particles:
                X = X[resample(lw, rng, resample_method)]
                if roughening > 0:
                    X = roughen(X, rng, roughening)
                lw = np.full(n_particles, -np.log(n_particles))
                counters["resampled"] += 1
        poses[k], covs[k] = circular_mean_pose(X, np.exp(lw))
        if progress and k % 500 == 0:
            progress(k, T)
    traj = Trajectory(log.stamp, poses, cov=covs)
    return SlamResult("mcl", traj, lm, dict(counters), meta={"particles": n_particles})
