"""Noise models calibrated from data: the residuals of an estimate (ideally a smoothed one) give
the sensor's range/bearing sigmas and the scale of the odometry noise.

Sensor: the range and bearing residuals of every sighting against the estimated pose and
landmark, outliers beyond ``outlier_sigma`` robust sigmas dropped (the filters gate those), RMS
of the rest. Motion: odometry errors are correlated over time (commanded velocities that lag,
slip that persists), so per-step residuals understate them; the odometry composed over windows
of ``window_s`` seconds is compared with the estimate's relative pose over the same window,
and the model's noise is scaled so that the windows' median normalised squared error is the
chi-square(3) median, each window's covariance propagated through the model step by step.
"""

from __future__ import annotations

import dataclasses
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
        The given motion model with ``alpha`` and ``time_var`` scaled by ``stats["motion_scale"]``.
    sensor : RangeBearingModel
        Range and bearing sigmas from the residuals (m, rad).
    stats : dict
        ``sightings``, ``sightings_outliers``, ``range_rms_m``, ``range_mad_m``,
        ``bearing_rms_rad``, ``bearing_mad_rad``, ``windows``, ``window_s``, ``motion_scale``,
        ``motion_nees_before``.
    """

    motion: OdometryMotionModel
    sensor: RangeBearingModel
    stats: dict[str, float] = field(default_factory=dict)


def _robust_rms(e: np.ndarray, k: float) -> tuple[float, float, int]:
    mad = 1.4826 * float(np.median(np.abs(e - np.median(e))))
    keep = np.abs(e) <= k * max(mad, 1e-12)
    return float(np.sqrt(np.mean(e[keep] ** 2))), mad, int((~keep).sum())


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose ``b`` in the frame of pose ``a`` (rows ``(N, 3)``)."""
    d = b[:, :2] - a[:, :2]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack(
        [c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], wrap_angle(b[:, 2] - a[:, 2])]
    )


def _window_nees(
    log: SlamLog, poses: np.ndarray, motion: OdometryMotionModel, window: int
) -> np.ndarray:
    """Per window of ``window`` steps: the normalised squared error of the composed odometry
    against the estimate's relative pose, under ``motion``'s propagated covariance."""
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
    log: SlamLog,
    result: SlamResult | Trajectory,
    *,
    motion: OdometryMotionModel | None = None,
    sensor: RangeBearingModel | None = None,
    landmarks: Landmarks | None = None,
    window_s: float = 2.0,
    outlier_sigma: float = 4.0,
) -> NoiseCalibration:
    """Calibrate the motion and sensor noise of ``log`` from the residuals of an estimate.

    Parameters
    ----------
    log : SlamLog
        The log the estimate was computed on.
    result : SlamResult or Trajectory
        The estimate: one pose per step of ``log``. A smoothed one (``least-squares``) is best;
        a filter's estimate leans towards the odometry and gives slightly low motion noise.
    motion, sensor : optional
        The models whose form is kept (default: :func:`robopercept.slam.run.default_models`).
    landmarks : Landmarks, optional
        Landmark positions (default: the result's map, else the log's).
    window_s : float
        Length of the odometry windows in s (longer than the odometry error's correlation).
    outlier_sigma : float
        Sightings beyond this many robust sigmas are left out of the sensor RMS.

    Returns
    -------
    NoiseCalibration
    """
    from robopercept.slam.run import default_models

    traj = result.trajectory if isinstance(result, SlamResult) else result
    if len(traj) != log.steps:
        raise InvalidInputError(
            f"result: expected one pose per log step ({log.steps}), got {len(traj)}"
        )
    poses = np.asarray(traj.poses, dtype=np.float64)
    if not np.all(np.isfinite(poses)):
        raise InvalidInputError(
            "result: the trajectory has NaN/Inf poses; calibrate from a finite one"
        )
    m0, s0, _ = default_models(log)
    motion, sensor = motion or m0, sensor or s0
    lm = (
        landmarks or (result.landmarks if isinstance(result, SlamResult) else None) or log.landmarks
    )
    if lm is None or len(lm) == 0:
        raise InvalidInputError("landmarks: the result has no map and the log no landmarks")
    if not window_s > 0:
        raise InvalidInputError(f"window_s: expected > 0, got {window_s}")
    stats: dict[str, Any] = {}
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
    sr, mad_r, out_r = _robust_rms(er, outlier_sigma)
    sb, mad_b, out_b = _robust_rms(eb, outlier_sigma)
    stats.update(
        sightings=int(ok.sum()),
        sightings_outliers=max(out_r, out_b),
        range_rms_m=sr,
        range_mad_m=mad_r,
        bearing_rms_rad=sb,
        bearing_mad_rad=mad_b,
    )
    # motion: scale of the model's noise from windows of composed odometry
    dt = float(np.median(np.diff(log.stamp))) if log.steps > 1 else 1.0
    window = max(1, round(window_s / max(dt, 1e-9)))
    nees = _window_nees(log, poses, motion, window)
    nees = nees[np.isfinite(nees)]
    if len(nees) < 5:
        raise InvalidInputError(
            f"log: {len(nees)} odometry windows of {window_s} s; at least 5 are needed (a shorter window_s?)"
        )
    # the median against chi-square(3)'s (2.366): windows where the robot stood still (the
    # model's noise is tiny there) or slipped must not set the scale
    scale = float(np.clip(np.median(nees) / 2.366, 1e-3, 1e3))
    stats.update(
        windows=len(nees),
        window_s=window * dt,
        motion_scale=scale,
        motion_nees_before=float(nees.mean()),
    )
    new_motion = dataclasses.replace(
        motion,
        alpha=tuple(a * scale for a in motion.alpha),  # type: ignore[arg-type]
        time_var=tuple(t * scale for t in motion.time_var),  # type: ignore[arg-type]
    )
    new_sensor = dataclasses.replace(sensor, sigma_range=sr, sigma_bearing=sb)
    return NoiseCalibration(new_motion, new_sensor, stats)
