"""Noise models calibrated from data, so that filters report the uncertainty they really have.

Two parts. The residuals of a reference trajectory (Vicon truth, or a smoothed estimate) give the
diagnostics: the sensor's range/bearing RMS, how much of that error persists between sightings,
and the odometry's error over windows. They show why a filter with the white-noise models the
residuals suggest is overconfident on MRCLAM (range errors with lag-1 autocorrelation 0.93-0.95,
odometry errors with heavy tails). The models are then chosen by consistency: the given models'
noise is scaled over a grid (motion x sensor) and the pair whose filter has a mean NEES against
the reference closest to the pose dimension (3), without a worse ATE, is returned.

Residuals: every sighting's range and bearing against the reference pose and landmark
(outliers beyond ``outlier_sigma`` robust sigmas dropped, RMS of the rest, lag-1 autocorrelation
between consecutive sightings of one landmark); the odometry composed over windows of
``window_s`` seconds against the reference's relative pose, normalised by the model's covariance
propagated over the window.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import wrap_angle
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.slam.models import OdometryMotionModel, RangeBearingModel
from robopercept.slam.result import SlamResult
from robopercept.types import Landmarks, Trajectory

__all__ = ["NoiseCalibration", "calibrate_noise"]


@dataclass
class NoiseCalibration:
    """Calibrated models and the residual statistics they came from.

    Attributes
    ----------
    motion : OdometryMotionModel
        The given motion model with ``alpha`` and ``time_var`` times ``stats["motion_scale"]``.
    sensor : RangeBearingModel
        The given sensor's sigmas times ``stats["sensor_scale"]``.
    stats : dict
        Residual diagnostics (``range_rms_m``, ``bearing_rms_rad``, their MADs and lag-1
        autocorrelations, ``window_nees_median``/``_p90`` of the odometry over ``window_s``) and
        the calibration (``method``, ``motion_scale``, ``sensor_scale``, ``nees_before``,
        ``nees_after``, ``ate_after_m``, ``grid`` of (motion, sensor, NEES, ATE)).
    """

    motion: OdometryMotionModel
    sensor: RangeBearingModel
    stats: dict[str, float] = field(default_factory=dict)


def _robust_rms(e: np.ndarray, k: float) -> tuple[float, float, np.ndarray]:
    """RMS of ``e`` within ``k`` robust sigmas, the robust sigma (1.4826 MAD) and the inliers."""
    mad = 1.4826 * float(np.median(np.abs(e - np.median(e))))
    keep = np.abs(e) <= k * max(mad, 1e-12)
    return float(np.sqrt(np.mean(e[keep] ** 2))), mad, keep


def _lag1(e: np.ndarray, key: np.ndarray, t: np.ndarray, max_gap: float) -> tuple[float, int]:
    """Lag-1 autocorrelation of residuals ``e`` and the number of pairs used.

    Pairs are consecutive sightings of one landmark (``key``) at most ``max_gap`` s apart.
    """
    order = np.lexsort((t, key))
    e, key, t = e[order], key[order], t[order]
    pair = (key[1:] == key[:-1]) & (np.diff(t) <= max_gap)
    if pair.sum() < 10:
        return 0.0, int(pair.sum())
    a, b = e[:-1][pair], e[1:][pair]
    a, b = a - a.mean(), b - b.mean()
    den = float(np.sqrt(np.sum(a * a) * np.sum(b * b)))
    return (float(np.sum(a * b) / den) if den > 0 else 0.0), int(pair.sum())


def _scaled_motion(motion: OdometryMotionModel, k: float) -> OdometryMotionModel:
    return dataclasses.replace(
        motion,
        alpha=tuple(a * k for a in motion.alpha),  # type: ignore[arg-type]
        time_var=tuple(t * k for t in motion.time_var),  # type: ignore[arg-type]
    )


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose ``b`` in the frame of pose ``a`` (rows ``(N, 3)``)."""
    d = b[:, :2] - a[:, :2]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack(
        [c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], wrap_angle(b[:, 2] - a[:, 2])]
    )


_LOCALIZATION = ("ekf-loc", "mcl")


def _ate(est: np.ndarray, ref: np.ndarray, align: bool) -> float:
    """Position RMSE (m) of poses ``est`` against ``ref`` ``(T, 3)``.

    After the least-squares 2-D rigid alignment when ``align`` (SLAM: its frame is its own),
    else as they are (eval.trajectory sits above slam in the layers, hence this small copy).
    """
    a, b = est[:, :2], ref[:, :2]
    if align:
        A, B = a - a.mean(axis=0), b - b.mean(axis=0)
        th = np.arctan2(np.sum(A[:, 0] * B[:, 1] - A[:, 1] * B[:, 0]), np.sum(A * B))
        c, s = np.cos(th), np.sin(th)
        a = A @ np.array([[c, s], [-s, c]]) + b.mean(axis=0)
    d = a - b
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def _window_nees(
    log: SlamLog, poses: np.ndarray, motion: OdometryMotionModel, window: int
) -> np.ndarray:
    """Normalised squared error of the composed odometry per window of ``window`` steps.

    Against the estimate's relative pose, under ``motion``'s covariance propagated step by step.
    """
    dt = np.diff(log.stamp)
    starts = np.arange(0, len(poses) - 1 - window, window)
    if len(starts) == 0:
        return np.zeros(0)
    out = []
    for k0 in starts:  # windows: few (hundreds), steps within one vectorised below
        x = np.zeros((1, 3))
        P = np.zeros((3, 3))
        for k in range(k0, k0 + window):
            u = log.odometry[k]
            G, V = motion.jacobians(x, u, float(dt[k]))
            P = G[0] @ P @ G[0].T + V[0] @ motion.noise_cov(u, float(dt[k])) @ V[0].T
            x = motion.predict(x, u)
        e = _relative(poses[k0 : k0 + 1], poses[k0 + window : k0 + window + 1])[0] - x[0]
        e[2] = wrap_angle(e[2])
        try:
            out.append(float(e @ np.linalg.solve(P + 1e-12 * np.eye(3), e)))
        except np.linalg.LinAlgError:
            continue
    return np.array(out)


def calibrate_noise(
    log: SlamLog | Sequence[SlamLog],
    result: SlamResult | Trajectory | Sequence[SlamResult | Trajectory],
    *,
    motion: OdometryMotionModel | None = None,
    sensor: RangeBearingModel | None = None,
    landmarks: Landmarks | None = None,
    method: str = "ekf-loc",
    motion_scales: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0, 16.0),
    sensor_scales: tuple[float, ...] = (1.0, 1.5, 2.0, 3.0),
    n_particles: int = 300,
    seed: int = 0,
    ate_tolerance: float = 0.05,
    window_s: float = 2.0,
    outlier_sigma: float = 4.0,
    max_gap: float = 1.0,
) -> NoiseCalibration:
    """Calibrate the motion and sensor noise of ``log`` from the residuals of an estimate.

    Parameters
    ----------
    log : SlamLog or sequence of SlamLog
        The calibration log(s): one source, so one form of model (several robots of a dataset
        make the models hold beyond one robot).
    result : SlamResult or Trajectory, or a sequence of them (one per log)
        The reference: one pose per step of its log, truth (a calibration log with motion
        capture) or a smoothed estimate (``least-squares``). Calibrate on one log, use the models
        on others.
    motion, sensor : optional
        The models whose form is kept (default: :func:`robopercept.slam.run.default_models`).
    landmarks : Landmarks, optional
        Landmark positions (default: the result's map, else the log's).
    method : str
        The estimator whose consistency is calibrated (``ekf-loc``, ``mcl``, ``fastslam2``, ...).
    motion_scales, sensor_scales
        The grid: variances of the motion model times ``motion_scales``, sensor sigmas times
        ``sensor_scales``.
    n_particles, seed
        Of the particle filters' runs.
    ate_tolerance : float
        A pair qualifies when every log's ATE is within this fraction (+ 1 cm) of that log's best
        on the grid (particle filters: their ATE varies by a few % from run to run).
    window_s : float
        Length of the odometry windows in s (longer than the odometry error's correlation).
    outlier_sigma : float
        Sightings beyond this many robust sigmas are left out of the sensor RMS.
    max_gap : float
        Consecutive sightings of a landmark at most this many s apart measure how much of the
        sensor error persists (a diagnostic: ``range_lag1``, ``bearing_lag1``).

    Returns
    -------
    NoiseCalibration
        The pair chosen among those whose ATE is within ``ate_tolerance`` of each log's best on
        the grid (if none is on every log: those whose worst ratio to the best is within
        ``ate_tolerance`` of the smallest worst ratio): the one whose worst log has its mean
        NEES closest to 3 (in log ratio). ATE is SE(2)-aligned for the SLAM methods.
    """
    from robopercept.slam.run import default_models, run_slam

    logs = [log] if isinstance(log, SlamLog) else list(log)
    refs = [result] if isinstance(result, (SlamResult, Trajectory)) else list(result)
    if not logs or len(refs) != len(logs):
        raise InvalidInputError(
            f"result: expected one reference per log ({len(logs)}), got {len(refs)}"
        )
    if not window_s > 0:
        raise InvalidInputError(f"window_s: expected > 0, got {window_s}")
    m0, s0, _ = default_models(logs[0])
    motion, sensor = motion or m0, sensor or s0
    poses_all, per_log = [], []
    for lg, ref in zip(logs, refs, strict=True):
        poses, lm = _reference(lg, ref, landmarks)
        poses_all.append(poses)
        per_log.append(
            {"log": lg.name, **_residuals(lg, poses, lm, motion, window_s, outlier_sigma, max_gap)}
        )
    grid = []
    for sm in motion_scales:
        for ss in sensor_scales:
            m = _scaled_motion(motion, sm)
            sn = dataclasses.replace(
                sensor, sigma_range=sensor.sigma_range * ss, sigma_bearing=sensor.sigma_bearing * ss
            )
            nees, ate = [], []
            for lg, poses in zip(logs, poses_all, strict=True):
                res = run_slam(
                    lg, method=method, motion=m, sensor=sn, n_particles=n_particles, seed=seed
                )
                filt = res.filtered or res.trajectory
                if filt.cov is None or not np.all(np.isfinite(filt.poses)):
                    nees.append(np.inf)
                    ate.append(np.inf)
                    continue
                e = filt.poses - poses
                e[:, 2] = wrap_angle(e[:, 2])
                x = np.linalg.solve(filt.cov, e[..., None])[..., 0]
                nees.append(float(np.mean(np.einsum("ni,ni->n", e, x))))
                ate.append(_ate(res.trajectory.poses, poses, method not in _LOCALIZATION))
            grid.append((sm, ss, np.array(nees), np.array(ate), m, sn))
    best_ate = np.min([g[3] for g in grid], axis=0)
    fine = [g for g in grid if np.all(g[3] <= (1 + ate_tolerance) * best_ate + 0.01)]
    if not fine:  # no pair is near the best ATE on every log: those nearest it on their worst
        ratio = [float(np.max(g[3] / np.maximum(best_ate, 1e-9))) for g in grid]
        fine = [
            g for g, r in zip(grid, ratio, strict=True) if r <= (1 + ate_tolerance) * min(ratio)
        ]
    sm, ss, nees_a, ate_a, new_motion, new_sensor = min(
        fine, key=lambda g: float(np.max(np.abs(np.log(g[2] / 3.0))))
    )
    if not np.all(np.isfinite(nees_a)):
        raise InvalidInputError(
            f"method {method!r}: no run gave a finite trajectory with covariances"
        )
    before = next((g for g in grid if g[0] == 1 and g[1] == 1), None)
    stats: dict[str, Any] = {
        "method": method,
        "motion_scale": sm,
        "sensor_scale": ss,
        "nees_before": [] if before is None else before[2].round(3).tolist(),
        "nees_after": nees_a.round(3).tolist(),
        "ate_after_m": ate_a.round(4).tolist(),
        "grid": [(g[0], g[1], g[2].round(3).tolist(), g[3].round(4).tolist()) for g in grid],
        "residuals": per_log,
    }
    return NoiseCalibration(new_motion, new_sensor, stats)


def _reference(
    log: SlamLog, result: SlamResult | Trajectory, landmarks: Landmarks | None
) -> tuple[np.ndarray, Landmarks]:
    traj = result.trajectory if isinstance(result, SlamResult) else result
    if len(traj) != log.steps:
        raise InvalidInputError(
            f"result: expected one pose per step of {log.name} ({log.steps}), got {len(traj)}"
        )
    poses = np.asarray(traj.poses, dtype=np.float64)
    if not np.all(np.isfinite(poses)):
        raise InvalidInputError(
            "result: the trajectory has NaN/Inf poses; calibrate from a finite one"
        )
    lm = (
        landmarks or (result.landmarks if isinstance(result, SlamResult) else None) or log.landmarks
    )
    if lm is None or len(lm) == 0:
        raise InvalidInputError("landmarks: the result has no map and the log no landmarks")
    return poses, lm


def _residuals(
    log: SlamLog,
    poses: np.ndarray,
    lm: Landmarks,
    motion: OdometryMotionModel,
    window_s: float,
    outlier_sigma: float,
    max_gap: float,
) -> dict[str, float]:
    """Residual diagnostics of one log against its reference (see the module docstring)."""
    stats: dict[str, float] = {}
    # sensor residuals of sightings of mapped landmarks
    pos = {int(i): p for i, p in zip(lm.ids, lm.pos, strict=True)}
    ok = np.array([int(i) in pos for i in log.meas_id], dtype=bool) & np.all(
        np.isfinite(log.meas_z), axis=1
    )
    if ok.sum() < 10:
        raise InvalidInputError(
            f"log: {int(ok.sum())} sightings of mapped landmarks; at least 10 are needed"
        )
    x = poses[log.meas_step[ok]]
    m = np.array([pos[int(i)] for i in log.meas_id[ok]])
    d = m - x[:, :2]
    er = log.meas_z[ok, 0] - np.hypot(d[:, 0], d[:, 1])
    eb = wrap_angle(log.meas_z[ok, 1] - (np.arctan2(d[:, 1], d[:, 0]) - x[:, 2]))
    sr, mad_r, keep_r = _robust_rms(er, outlier_sigma)
    sb, mad_b, keep_b = _robust_rms(eb, outlier_sigma)
    # errors that persist between sightings (a landmark's position error, a range bias at that
    # distance) are not independent draws: a filter fusing them as such is overconfident
    t = log.stamp[log.meas_step[ok]]
    ids = log.meas_id[ok]
    rho_r, pairs = _lag1(er[keep_r], ids[keep_r], t[keep_r], max_gap)
    rho_b, _ = _lag1(eb[keep_b], ids[keep_b], t[keep_b], max_gap)
    stats.update(
        sightings=int(ok.sum()),
        sightings_outliers=int(max((~keep_r).sum(), (~keep_b).sum())),
        range_rms_m=sr,
        range_mad_m=mad_r,
        bearing_rms_rad=sb,
        bearing_mad_rad=mad_b,
        range_lag1=rho_r,
        bearing_lag1=rho_b,
        lag1_pairs=pairs,
    )
    # motion: the model's odometry error over windows (diagnostic)
    dt = float(np.median(np.diff(log.stamp))) if log.steps > 1 else 1.0
    window = max(1, round(window_s / max(dt, 1e-9)))
    wn = _window_nees(log, poses, motion, window)
    wn = wn[np.isfinite(wn)]
    stats.update(
        windows=len(wn),
        window_s=window * dt,
        window_nees_median=float(np.median(wn)) if len(wn) else float("nan"),
        window_nees_p90=float(np.quantile(wn, 0.9)) if len(wn) else float("nan"),
    )
    return stats
