"""Path post-processing for 2-D paths.

Line-of-sight shortcutting, then corner rounding with circular arcs into a curvature-bounded path,
every piece re-checked against the checker.

Shortcutting never brings the path closer to obstacles than the input path was locally (capped
at ``margin`` m of slack), so a clearance-aware A* path stays clear after it. Each corner of
the shortcut polyline becomes an arc tangent to both legs, with the largest radius that fits
(up to ``max_radius``, no overlap with the neighbouring arcs) and stays collision-free; a
corner where no radius >= ``min_turn_radius`` is free stays sharp and is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.core.validate import as_points, check_positive
from robopercept.plan.checkers import CollisionChecker, segments_clearance

__all__ = ["SmoothPath", "path_length", "shortcut", "smooth_path"]


def path_length(xy: np.ndarray) -> float:
    """Length m of a polyline ``(K, D)``."""
    xy = np.asarray(xy, dtype=np.float64)
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0


def shortcut(checker: CollisionChecker, path: np.ndarray, *, margin: float = 0.0) -> np.ndarray:
    """Greedy line-of-sight shortcutting of a path ``(K, D)``.

    From each kept vertex, jump to the farthest later vertex whose straight connection keeps
    clearance >= ``min(margin, smallest clearance of the skipped part of the input)``.

    Returns the kept vertices ``(J, D)``.
    """
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or len(p) == 0:
        raise InvalidInputError(f"path: expected a non-empty (K, D) array, got shape {p.shape}")
    if len(p) <= 2:
        return p.copy()
    m = check_positive(margin, "margin", strict=False)
    # clearance of each input leg, so the slack of any skipped stretch is a running minimum
    leg = segments_clearance(checker, p[:-1], p[1:])
    keep = [0]
    i = 0
    while i < len(p) - 1:
        j = np.arange(i + 1, len(p))
        need = np.clip(np.minimum.accumulate(leg[i:]), 0.0, m)
        best = i + 1
        for lo in range(len(j), 0, -256):  # farthest candidates first, in chunks
            cand = j[max(lo - 256, 0) : lo]
            ok = (
                segments_clearance(checker, np.repeat(p[i : i + 1], len(cand), 0), p[cand])
                >= (need[cand - i - 1])
            )
            if ok.any():
                best = int(cand[np.flatnonzero(ok)[-1]])
                break
        keep.append(best)
        i = best
    return p[keep]


@dataclass
class SmoothPath:
    """A dense, curvature-bounded 2-D path.

    ``xy (K, 2)`` m with ``heading (K,)`` rad and signed ``curvature (K,)`` 1/m; ``radius (C,)``
    m of each rounded corner of ``vertices (C + 2, 2)`` (0 = left sharp); status ``ok`` when
    every corner has radius >= the minimum turn radius, else ``questionable``.
    """

    status: Status
    xy: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    vertices: np.ndarray
    radius: np.ndarray
    length: float
    min_clearance: float

    @property
    def ok(self) -> bool:
        """True when the status is ``ok``."""
        return self.status == Status.OK


def _arc(v: np.ndarray, u1: np.ndarray, u2: np.ndarray, r: float, step: float):
    """Arc of radius ``r`` tangent to the legs into and out of vertex ``v`` (unit dirs u1, u2)."""
    turn = np.arctan2(u1[0] * u2[1] - u1[1] * u2[0], u1 @ u2)
    t = r * np.tan(abs(turn) / 2)
    p0 = v - u1 * t
    side = np.sign(turn)
    normal = np.array([-u1[1], u1[0]]) * side
    centre = p0 + normal * r
    a0 = np.arctan2(p0[1] - centre[1], p0[0] - centre[0])
    n = max(int(np.ceil(abs(turn) * r / step)), 2)
    ang = a0 + np.linspace(0.0, turn, n + 1)
    pts = centre + r * np.stack([np.cos(ang), np.sin(ang)], 1)
    return pts, t, side / r


def smooth_path(
    checker: CollisionChecker,
    vertices: np.ndarray,
    *,
    min_turn_radius: float = 0.0,
    max_radius: float = 2.0,
    step: float = 0.05,
) -> SmoothPath:
    """Round the corners of a collision-free polyline ``vertices (K, 2)`` into arcs.

    The input is typically :func:`shortcut`'s output; returns the path sampled every ``step`` m.
    """
    v = as_points(vertices, "vertices", 2)
    if len(v) < 2:
        raise InvalidInputError(f"vertices: need at least 2 points, got {len(v)}")
    rmin = check_positive(min_turn_radius, "min_turn_radius", strict=False)
    rmax = check_positive(max_radius, "max_radius")
    step = check_positive(step, "step")
    keep = np.concatenate([[True], np.linalg.norm(np.diff(v, axis=0), axis=1) > 1e-12])
    v = v[keep]
    legs = np.diff(v, axis=0)
    seg_len = np.linalg.norm(legs, axis=1)
    u = legs / np.maximum(seg_len, 1e-12)[:, None]
    pieces: list[np.ndarray] = [v[:1]]
    kappa: list[np.ndarray] = [np.zeros(1)]
    radii = np.zeros(max(len(v) - 2, 0))
    sharp = False
    used_out = 0.0  # tangent length the previous arc took from the current leg's start
    for k in range(1, len(v) - 1):
        u1, u2 = u[k - 1], u[k]
        turn = abs(np.arctan2(u1[0] * u2[1] - u1[1] * u2[0], u1 @ u2))
        arc = None
        if turn > 1e-6:
            avail = min(seg_len[k - 1] - used_out, seg_len[k] / 2)
            r = min(rmax, avail / np.tan(turn / 2))
            while r >= max(rmin, 1e-3):
                pts, t, kap = _arc(v[k], u1, u2, r, step)
                if np.all(segments_clearance(checker, pts[:-1], pts[1:]) >= 0):
                    arc = (pts, t, kap)
                    break
                r *= 0.7
        start = pieces[-1][-1]
        if arc is None:
            end = v[k]
            if turn > 1e-6:
                sharp = sharp or rmin > 0
            used_out = 0.0
        else:
            pts, t, kap = arc
            radii[k - 1] = 1.0 / abs(kap)
            end = pts[0]
            used_out = t
        n = max(int(np.ceil(np.linalg.norm(end - start) / step)), 1)
        line = start + np.linspace(0, 1, n + 1)[1:, None] * (end - start)
        pieces.append(line)
        kappa.append(np.zeros(len(line)))
        if arc is not None:
            pieces.append(pts[1:])
            kappa.append(np.full(len(pts) - 1, kap))
    start = pieces[-1][-1]
    n = max(int(np.ceil(np.linalg.norm(v[-1] - start) / step)), 1)
    pieces.append(start + np.linspace(0, 1, n + 1)[1:, None] * (v[-1] - start))
    kappa.append(np.zeros(n))
    xy = np.concatenate(pieces)
    curv = np.concatenate(kappa)
    d = np.diff(xy, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    heading = np.concatenate([heading, heading[-1:]]) if len(heading) else np.zeros(len(xy))
    clear = segments_clearance(checker, xy[:-1], xy[1:]) if len(xy) > 1 else checker.clearance(xy)
    return SmoothPath(
        Status.QUESTIONABLE if sharp else Status.OK,
        xy,
        heading,
        curv,
        v,
        radii,
        path_length(xy),
        float(clear.min()) if len(clear) else 0.0,
    )
