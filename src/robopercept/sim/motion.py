"""Unicycle kinematics and the standard odometry noise model (Thrun et al., *Probabilistic
Robotics*, ch. 5.4) with parameters ``alpha = (a1, a2, a3, a4)``."""

from __future__ import annotations

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array
from robopercept.geometry.angles import wrap_angle

__all__ = ["odometry_from_poses", "sample_odometry", "unicycle_step"]


def unicycle_step(
    poses: np.ndarray, v: np.ndarray | float, w: np.ndarray | float, dt: float
) -> np.ndarray:
    """Exact unicycle motion of ``(M, 3)`` poses ``x y theta`` for speed ``v`` m/s and turn rate
    ``w`` rad/s held for ``dt`` s (circular arcs; straight lines as the limit w -> 0)."""
    p = as_array(poses, "poses", shape=(None, 3))
    v = np.broadcast_to(np.asarray(v, dtype=np.float64), (len(p),))
    w = np.broadcast_to(np.asarray(w, dtype=np.float64), (len(p),))
    th = p[:, 2]
    dth = w * dt
    small = np.abs(dth) < 1e-9
    safe_w = np.where(small, 1.0, w)
    # arc: r = v / w; straight-line limit uses the midpoint heading (exact when w = 0)
    dx = np.where(
        small, v * dt * np.cos(th + 0.5 * dth), v / safe_w * (np.sin(th + dth) - np.sin(th))
    )
    dy = np.where(
        small, v * dt * np.sin(th + 0.5 * dth), -v / safe_w * (np.cos(th + dth) - np.cos(th))
    )
    return np.stack([p[:, 0] + dx, p[:, 1] + dy, wrap_angle(th + dth)], axis=1)


def odometry_from_poses(prev: np.ndarray, cur: np.ndarray) -> np.ndarray:
    """Odometry ``(rot1, trans, rot2)`` between pose rows ``(N, 3)`` -> ``(N, 3)``."""
    a = as_array(prev, "prev", shape=(None, 3))
    b = as_array(cur, "cur", shape=(len(a), 3))
    d = b[:, :2] - a[:, :2]
    trans = np.hypot(d[:, 0], d[:, 1])
    heading = np.where(trans > 1e-12, np.arctan2(d[:, 1], d[:, 0]), a[:, 2])
    rot1 = wrap_angle(heading - a[:, 2])
    rot2 = wrap_angle(b[:, 2] - a[:, 2] - rot1)
    return np.stack([rot1, trans, rot2], axis=1)


def _check_alpha(alpha: object) -> np.ndarray:
    a = as_array(np.ravel(np.asarray(alpha, dtype=np.float64)), "alpha", shape=(4,))
    if np.any(a < 0):
        raise InvalidInputError(
            f"alpha: expected four non-negative noise parameters, got {a.tolist()}"
        )
    return a


def odometry_noise_std(odom: np.ndarray, alpha: object) -> np.ndarray:
    """Standard deviations ``(N, 3)`` of ``(rot1, trans, rot2)`` under the alpha model."""
    a1, a2, a3, a4 = _check_alpha(alpha)
    r1, t, r2 = np.abs(odom[:, 0]), odom[:, 1], np.abs(odom[:, 2])
    return np.stack(
        [
            np.sqrt(a1 * r1**2 + a2 * t**2),
            np.sqrt(a3 * t**2 + a4 * (r1**2 + r2**2)),
            np.sqrt(a1 * r2**2 + a2 * t**2),
        ],
        axis=1,
    )


def sample_odometry(odom: np.ndarray, alpha: object, rng: np.random.Generator) -> np.ndarray:
    """Noisy odometry readings ``(N, 3)``: each of ``rot1, trans, rot2`` perturbed by a zero-mean
    Gaussian whose variance is ``a1 rot² + a2 trans²`` (rotations) or ``a3 trans² + a4 (rot1² +
    rot2²)`` (translation). The alphas are variances per unit² (the book's convention)."""
    o = as_array(odom, "odom", shape=(None, 3))
    noisy = o + rng.normal(size=o.shape) * odometry_noise_std(o, alpha)
    noisy[:, 0] = wrap_angle(noisy[:, 0])
    noisy[:, 2] = wrap_angle(noisy[:, 2])
    return noisy
