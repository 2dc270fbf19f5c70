"""Joint-space trajectories between waypoints.

Synchronised trapezoidal velocity profiles and quintic polynomials (zero velocity and acceleration
at both ends), each timed so that every joint respects its velocity and acceleration limits.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array, check_positive

__all__ = ["JointTrajectory", "quintic", "trapezoidal"]


@dataclass
class JointTrajectory:
    """A sampled joint trajectory through waypoints.

    Times ``t (T,)`` s, positions ``q (T, n)`` rad, velocities ``qd`` rad/s, accelerations
    ``qdd`` rad/s^2, and ``segment_end (S,)`` s, when each leg ends.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    segment_end: np.ndarray

    @property
    def duration(self) -> float:
        """Total time s."""
        return float(self.t[-1])


def _inputs(waypoints: object, v_max: object, a_max: object, dt: float):
    w = as_array(waypoints, "waypoints")
    if w.ndim != 2 or len(w) < 2:
        raise InvalidInputError(
            f"waypoints: expected (K >= 2, n) joint angles, got shape {w.shape}"
        )
    n = w.shape[1]
    v = np.broadcast_to(as_array(v_max, "v_max"), (n,)).astype(np.float64)
    a = np.broadcast_to(as_array(a_max, "a_max"), (n,)).astype(np.float64)
    if np.any(v <= 0) or np.any(a <= 0):
        raise InvalidInputError(f"v_max and a_max must be positive, got {v} and {a}")
    return w, v, a, check_positive(dt, "dt")


def _stitch(legs: list[tuple[float, object]], w: np.ndarray, dt: float) -> JointTrajectory:
    ends = np.cumsum([d for d, _ in legs])
    t = np.arange(0.0, ends[-1] + 0.5 * dt, dt)
    t[-1] = min(t[-1], ends[-1])
    if t[-1] < ends[-1]:
        t = np.append(t, ends[-1])
    q = np.empty((len(t), w.shape[1]))
    qd, qdd = np.empty_like(q), np.empty_like(q)
    starts = np.concatenate([[0.0], ends[:-1]])
    seg = np.clip(np.searchsorted(ends, t, side="left"), 0, len(legs) - 1)
    for k, (dur, fn) in enumerate(legs):
        m = seg == k
        q[m], qd[m], qdd[m] = fn(np.clip(t[m] - starts[k], 0.0, dur))  # type: ignore[operator]
    return JointTrajectory(t, q, qd, qdd, ends)


def trapezoidal(
    waypoints: object, *, v_max: object = 1.0, a_max: object = 2.0, dt: float = 0.01
) -> JointTrajectory:
    """Stop-at-each-waypoint trapezoidal profiles, synchronised.

    Per leg all joints follow one minimum-time profile of the path fraction, limited by the
    tightest joint (triangular when the leg is too short to reach cruise speed).

    Limits ``(n,)`` or scalars, rad/s, rad/s^2.
    """
    w, v, a, dt = _inputs(waypoints, v_max, a_max, dt)
    legs = []
    for q0, q1 in itertools.pairwise(w):
        d = q1 - q0
        dist = np.abs(d)
        moving = dist > 0
        if not moving.any():
            legs.append(
                (
                    0.0,
                    lambda s, q0=q0, d=d: (
                        q0 + 0 * s[:, None],
                        0 * d + 0 * s[:, None],
                        0 * d + 0 * s[:, None],
                    ),
                )
            )
            continue
        # one profile of the path fraction s in [0, 1], limited by the tightest joint
        vs = float((v[moving] / dist[moving]).min())
        acs = float((a[moving] / dist[moving]).min())
        if vs * vs >= acs:  # triangular: the cruise speed is never reached
            ta = float(np.sqrt(1.0 / acs))
            dur, peak = 2 * ta, acs * ta
        else:
            ta = vs / acs
            dur, peak = 1.0 / vs + ta, vs

        def profile(t, q0=q0, d=d, dur=dur, ta=ta, peak=peak, acc=acs):
            t = t[:, None]
            pos = np.where(
                t < ta,
                0.5 * acc * t**2,
                np.where(
                    t <= dur - ta,
                    0.5 * acc * ta**2 + peak * (t - ta),
                    1.0 - 0.5 * acc * (dur - t) ** 2,
                ),
            )
            vel = np.where(t < ta, acc * t, np.where(t <= dur - ta, peak, acc * (dur - t)))
            ac = np.where(t < ta, acc, np.where(t <= dur - ta, 0.0, -acc))
            return q0 + pos * d, vel * d, ac * d

        legs.append((dur, profile))
    return _stitch(legs, w, dt)


def quintic(
    waypoints: object, *, v_max: object = 1.0, a_max: object = 2.0, dt: float = 0.01
) -> JointTrajectory:
    """Rest-to-rest quintic legs ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``.

    Each leg lasts the shortest time at which every joint stays within ``v_max`` (peak ``1.875 d
    / T``) and ``a_max`` (peak ``5.7735 d / T^2``).
    """
    w, v, a, dt = _inputs(waypoints, v_max, a_max, dt)
    legs = []
    for q0, q1 in itertools.pairwise(w):
        d = q1 - q0
        dist = np.abs(d)
        dur = float(max((1.875 * dist / v).max(), np.sqrt(10 / np.sqrt(3) * dist / a).max()))

        def poly(s, q0=q0, d=d, dur=dur):
            if dur <= 0:
                return q0 + 0 * s[:, None], 0 * d + 0 * s[:, None], 0 * d + 0 * s[:, None]
            tau = (s / dur)[:, None]
            pos = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
            vel = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / dur
            acc = (60 * tau - 180 * tau**2 + 120 * tau**3) / dur**2
            return q0 + pos * d, vel * d, acc * d

        legs.append((dur, poly))
    return _stitch(legs, w, dt)
