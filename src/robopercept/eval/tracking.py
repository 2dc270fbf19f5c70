"""Scores of a 6-DoF object tracker against truth: per-frame pose errors, losses, recovery.

The error of frame ``k`` compares the estimated and true ``camera_T_object``: the distance
between the object origins in the camera (m) and the angle of ``R_est^T R_true`` (rad). Frames
the tracker reported lost count in ``lost`` and are left out of the error statistics (a lost
tracker reports its last good pose, which is not an estimate of this frame).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3

__all__ = ["TrackingScore", "pose_error", "recovery_frames", "score_tracking"]


def pose_error(estimate: SE3, truth: SE3) -> tuple[float, float]:
    """Translation (m) and rotation (rad) error of one ``camera_T_object`` estimate."""
    dt = float(np.linalg.norm(estimate.translation - truth.translation))
    dr = float(np.linalg.norm((estimate.rotation.inverse() @ truth.rotation).log()))
    return dt, dr


def recovery_frames(lost: np.ndarray, occluded: np.ndarray) -> int | None:
    """Frames after the last occluded frame until the first tracked one.

    0 when the first frame after the occlusion is tracked; None when tracking never resumes
    (or there was no occlusion, or it lasts to the end).
    """
    lost = np.asarray(lost, bool)
    occ = np.flatnonzero(np.asarray(occluded, bool))
    if len(occ) == 0 or occ[-1] + 1 >= len(lost):
        return None
    after = np.flatnonzero(~lost[occ[-1] + 1 :])
    return int(after[0]) if len(after) else None


@dataclass(frozen=True)
class TrackingScore:
    """Per-frame errors and flags of one tracked sequence.

    ``err_m``/``err_rad`` ``(N,)`` (NaN on lost frames), ``lost``/``reinitialised`` ``(N,)``.
    """

    err_m: np.ndarray
    err_rad: np.ndarray
    lost: np.ndarray
    reinitialised: np.ndarray

    @property
    def median_mm(self) -> float:
        """Median translation error over the tracked frames, mm (NaN when none)."""
        return _nanstat(np.nanmedian, self.err_m) * 1000

    @property
    def median_deg(self) -> float:
        """Median rotation error over the tracked frames, degrees."""
        return float(np.rad2deg(_nanstat(np.nanmedian, self.err_rad)))

    @property
    def lost_frames(self) -> int:
        """Number of frames reported lost."""
        return int(self.lost.sum())

    def to_dict(self) -> dict[str, float | int | None]:
        """Summary for ``metrics.json`` (strict JSON: non-finite as None)."""

        def f(v: float) -> float | None:
            return round(float(v), 4) if np.isfinite(v) else None

        p90 = _nanstat(lambda a: np.nanpercentile(a, 90), self.err_m) * 1000
        p90r = float(np.rad2deg(_nanstat(lambda a: np.nanpercentile(a, 90), self.err_rad)))
        return {
            "frames": len(self.lost),
            "median_mm": f(self.median_mm),
            "median_deg": f(self.median_deg),
            "p90_mm": f(p90),
            "p90_deg": f(p90r),
            "lost_frames": self.lost_frames,
            "reinitialisations": int(self.reinitialised.sum()),
        }


def _nanstat(fn: object, a: np.ndarray) -> float:
    if not np.isfinite(a).any():
        return float("nan")
    return float(fn(a))  # type: ignore[operator]


def score_tracking(
    estimates: Sequence[SE3],
    truth: Sequence[SE3],
    lost: Sequence[bool] | None = None,
    reinitialised: Sequence[bool] | None = None,
) -> TrackingScore:
    """Score a tracker's per-frame ``camera_T_object`` estimates against the truth."""
    if len(estimates) != len(truth):
        raise InvalidInputError(
            f"score_tracking: {len(estimates)} estimates for {len(truth)} truth poses"
        )
    n = len(truth)
    lo = np.zeros(n, bool) if lost is None else np.asarray(lost, bool)
    re = np.zeros(n, bool) if reinitialised is None else np.asarray(reinitialised, bool)
    if len(lo) != n or len(re) != n:
        raise InvalidInputError("score_tracking: lost/reinitialised must have one flag per frame")
    e = np.array([pose_error(a, b) for a, b in zip(estimates, truth, strict=True)]).reshape(-1, 2)
    em, er = e[:, 0].copy(), e[:, 1].copy()
    em[lo], er[lo] = np.nan, np.nan
    return TrackingScore(em, er, lo, re)
