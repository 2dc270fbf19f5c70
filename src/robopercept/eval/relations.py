"""The relation metric of Kümmerle et al. 2009 ("On measuring the accuracy of SLAM algorithms").

For every ground-truth relation between the scans stamped ``t1`` and ``t2``, the estimated
relative pose ``inv(x1) x2`` is compared with the relation: translational error
``|(x, y)_est - (x, y)*|`` and rotational error ``|wrap(yaw_est - yaw*)|``; reported as mean and
standard deviation of the absolute and the squared errors. Relation endpoints are found by
stamp value (logs like Intel's are not monotonic in file order); endpoints with no scan within
``tol`` are counted and named, not guessed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.geometry.angles import wrap_angle
from robopercept.geometry.kinematics import relative_poses
from robopercept.io.relations import Relations

__all__ = ["RelationErrors", "relation_errors"]


@dataclass(frozen=True)
class RelationErrors:
    """Per-relation errors and their summary (m, deg).

    Attributes
    ----------
    trans, rot : (K,) float
        Translational (m) and rotational (rad) error of each scored relation.
    used : (K,) int
        Index of each scored relation in the relation file.
    missing : list of float
        Stamps of relation endpoints with no scan (their relations are not scored).
    """

    trans: np.ndarray
    rot: np.ndarray
    used: np.ndarray
    missing: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        """Mean and standard deviation of the absolute and squared errors, and the counts.

        Keys: ``trans_mean_m``, ``trans_std_m``, ``trans_sq_mean_m2``, ``trans_sq_std_m2``,
        ``rot_mean_deg``, ``rot_std_deg``, ``rot_sq_mean_deg2``, ``rot_sq_std_deg2``,
        ``relations_scored``, ``relations_missing``.
        """
        rd = np.degrees(self.rot)
        t = self.trans
        nan = float("nan")
        return {
            "relations_scored": int(t.size),
            "relations_missing": len(self.missing),
            "trans_mean_m": float(t.mean()) if t.size else nan,
            "trans_std_m": float(t.std()) if t.size else nan,
            "trans_sq_mean_m2": float((t**2).mean()) if t.size else nan,
            "trans_sq_std_m2": float((t**2).std()) if t.size else nan,
            "rot_mean_deg": float(rd.mean()) if t.size else nan,
            "rot_std_deg": float(rd.std()) if t.size else nan,
            "rot_sq_mean_deg2": float((rd**2).mean()) if t.size else nan,
            "rot_sq_std_deg2": float((rd**2).std()) if t.size else nan,
        }


def _lookup(stamps: np.ndarray, query: np.ndarray, tol: float) -> np.ndarray:
    order = np.argsort(stamps, kind="stable")
    s = stamps[order]
    j = (
        np.clip(np.searchsorted(s, query), 1, s.size - 1)
        if s.size > 1
        else np.zeros(query.size, int)
    )
    if s.size > 1:
        left = np.abs(query - s[j - 1]) <= np.abs(query - s[j])
        j = np.where(left, j - 1, j)
    ok = np.abs(s[j] - query) <= tol
    return np.where(ok, order[j], -1)


def relation_errors(
    stamps: np.ndarray, poses: np.ndarray, relations: Relations, *, tol: float = 1e-3
) -> RelationErrors:
    """Score ``poses`` (N, 3: x, y, theta per scan stamped ``stamps``) on ``relations``.

    Parameters
    ----------
    stamps : (N,) float
        s of each pose (the log's scan stamps, any order).
    poses : (N, 3) float
        Estimated poses (any global frame: only relative poses are compared).
    relations : Relations
        Ground truth.
    tol : float
        s; largest stamp difference for an endpoint to match a scan.
    """
    t = np.asarray(stamps, float)
    x = np.asarray(poses, float)
    if t.ndim != 1 or x.shape != (t.size, 3) or t.size == 0:
        raise InvalidInputError(f"stamps (N,) and poses (N, 3) needed, got {t.shape} and {x.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise InvalidInputError("stamps and poses must be finite")
    i1 = _lookup(t, relations.t1, tol)
    i2 = _lookup(t, relations.t2, tol)
    ok = (i1 >= 0) & (i2 >= 0)
    missing = sorted(
        {float(v) for v in relations.t1[i1 < 0]} | {float(v) for v in relations.t2[i2 < 0]}
    )
    est = relative_poses(x[i1[ok]], x[i2[ok]])
    ref = relations.rel[ok]
    trans = np.hypot(est[:, 0] - ref[:, 0], est[:, 1] - ref[:, 1])
    rot = np.abs(wrap_angle(est[:, 2] - ref[:, 2]))
    return RelationErrors(trans, rot, np.flatnonzero(ok), missing)
