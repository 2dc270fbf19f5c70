"""Vectorised 2-D ray casting against wall segments and cylinders.

Each segment is tested only against the beams inside the angle it subtends from the origin
(found with ``searchsorted``), so the work grows with the beams that can hit it, not with
beams x segments. Exact up to floating point: it solves the 2x2 line system per pair.
"""

from __future__ import annotations

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array

__all__ = ["cast_rays", "ray_hits", "segments_intersect"]

_TWO_PI = 2.0 * np.pi
_PAD = 1e-9  # rad: beams exactly through a segment end point are kept


def _candidate_pairs(
    sorted_ang: np.ndarray, p: np.ndarray, e: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(sorted-beam index, segment index) pairs whose beam lies in the segment's angular span."""
    a1 = np.arctan2(p[:, 1], p[:, 0])
    q = p + e
    a2 = np.arctan2(q[:, 1], q[:, 0])
    span = np.mod(a2 - a1 + np.pi, _TWO_PI) - np.pi  # signed, in [-pi, pi)
    lo = np.where(span >= 0, a1, a2) - _PAD
    width = np.abs(span) + 2 * _PAD
    # a segment passing (almost) through the origin subtends up to pi: test it against every beam
    near = np.abs(p[:, 0] * e[:, 1] - p[:, 1] * e[:, 0]) < 1e-12 * np.maximum(
        np.sum(e * e, 1), 1e-300
    )
    lo = np.where(near, -np.pi, lo)
    width = np.where(near, _TWO_PI + 1.0, width)
    lo = np.mod(lo + np.pi, _TWO_PI) - np.pi
    hi = lo + width
    n = len(sorted_ang)
    # first range [lo, min(hi, pi)], wrapped remainder [-pi, hi - 2 pi]
    s1 = np.searchsorted(sorted_ang, lo, side="left")
    e1 = np.searchsorted(sorted_ang, np.minimum(hi, np.pi), side="right")
    s2 = np.zeros_like(s1)
    e2 = np.where(
        hi > np.pi, np.searchsorted(sorted_ang, np.minimum(hi - _TWO_PI, lo), side="right"), 0
    )
    full = width >= _TWO_PI
    s1, e1, e2 = np.where(full, 0, s1), np.where(full, n, e1), np.where(full, 0, e2)
    starts = np.concatenate([s1, s2])
    counts = np.maximum(np.concatenate([e1 - s1, e2 - s2]), 0)
    seg_idx = np.tile(np.arange(len(p)), 2)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    rep_seg = np.repeat(seg_idx, counts)
    offs = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    beam = np.repeat(starts, counts) + offs
    return beam, rep_seg


def cast_rays(
    origin: np.ndarray,
    angles: np.ndarray,
    segments: np.ndarray,
    max_range: float = np.inf,
    circles: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Distance from ``origin (2,)`` m along world-frame ``angles (B,)`` rad to the nearest of
    ``segments (S, 4)`` (``x1 y1 x2 y2`` m) and ``circles (C, 3)`` (``x y radius`` m).

    Returns ``ranges (B,)`` (NaN where nothing is hit within ``max_range``) and ``hit (B,)``: the
    segment index, ``S + k`` for circle ``k``, or -1.
    """
    o = as_array(origin, "origin", shape=(2,))
    ang = as_array(np.ravel(angles), "angles")
    seg = as_array(
        np.asarray(segments, dtype=np.float64).reshape(-1, 4), "segments", shape=(None, 4)
    )
    if not max_range > 0:
        raise InvalidInputError(f"max_range: expected > 0 m, got {max_range}")
    b = len(ang)
    ranges = np.full(b, np.inf)
    hit = np.full(b, -1, dtype=np.int64)
    if len(seg) and b:
        wrapped = np.mod(ang + np.pi, _TWO_PI) - np.pi
        order = np.argsort(wrapped, kind="stable")
        sa = wrapped[order]
        p = seg[:, :2] - o
        e = seg[:, 2:] - seg[:, :2]
        bi, si = _candidate_pairs(sa, p, e)
        if len(bi):
            dx, dy = np.cos(sa)[bi], np.sin(sa)[bi]
            ex, ey = e[si, 0], e[si, 1]
            px, py = p[si, 0], p[si, 1]
            den = dx * ey - dy * ex
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (px * ey - py * ex) / den
                u = (px * dy - py * dx) / den
            t[~((den != 0) & (t > 1e-12) & (u >= -1e-12) & (u <= 1 + 1e-12))] = np.inf
            best = np.full(b, np.inf)
            np.minimum.at(best, bi, t)
            win = np.isfinite(t) & (t == best[bi])
            ranges[order] = best
            hs = np.full(b, -1, dtype=np.int64)
            hs[bi[win]] = si[win]
            hit[order] = hs
    if circles is not None and len(circles) and b:
        c = as_array(circles, "circles", shape=(None, 3))
        d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        rel = c[:, :2] - o  # (C, 2)
        proj = d @ rel.T  # (B, C)
        perp2 = np.sum(rel * rel, 1)[None, :] - proj**2
        disc = c[None, :, 2] ** 2 - perp2
        with np.errstate(invalid="ignore"):
            root = np.sqrt(disc)
        t_in = proj - root
        t = np.where(t_in > 1e-12, t_in, proj + root)  # origin inside a cylinder: its exit point
        t = np.where((disc >= 0) & (t > 1e-12), t, np.inf)
        j = np.argmin(t, axis=1)
        tc = t[np.arange(b), j]
        closer = tc < ranges
        ranges[closer] = tc[closer]
        hit[closer] = len(seg) + j[closer]
    miss = ~np.isfinite(ranges) | (ranges > max_range)
    ranges[miss] = np.nan
    hit[miss] = -1
    return ranges, hit


def ray_hits(
    origin: np.ndarray, angles: np.ndarray, segments: np.ndarray, circles: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every crossing of the rays with segments and circles, not just the nearest.

    Returns ``beam (P,)``, ``obstacle (P,)`` (segment index or ``S + k`` for circle ``k``), distance
    ``t (P,)`` m and ``u (P,)``: position along the segment in [0, 1], or the angle on the
    circle in rad. Circles give their entry point only (the surface a camera sees).
    """
    o = np.asarray(origin, dtype=np.float64)
    ang = np.ravel(np.asarray(angles, dtype=np.float64))
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    out_b, out_o, out_t, out_u = [], [], [], []
    if len(seg) and len(ang):
        wrapped = np.mod(ang + np.pi, _TWO_PI) - np.pi
        order = np.argsort(wrapped, kind="stable")
        sa = wrapped[order]
        p = seg[:, :2] - o
        e = seg[:, 2:] - seg[:, :2]
        bi, si = _candidate_pairs(sa, p, e)
        dx, dy = np.cos(sa)[bi], np.sin(sa)[bi]
        ex, ey, px, py = e[si, 0], e[si, 1], p[si, 0], p[si, 1]
        den = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (px * ey - py * ex) / den
            u = (px * dy - py * dx) / den
        ok = (den != 0) & (t > 1e-12) & (u >= -1e-12) & (u <= 1 + 1e-12)
        out_b.append(order[bi[ok]])
        out_o.append(si[ok])
        out_t.append(t[ok])
        out_u.append(np.clip(u[ok], 0.0, 1.0))
    if circles is not None and len(circles) and len(ang):
        c = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
        d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        rel = c[:, :2] - o
        proj = d @ rel.T
        disc = c[None, :, 2] ** 2 - (np.sum(rel * rel, 1)[None, :] - proj**2)
        with np.errstate(invalid="ignore"):
            t = proj - np.sqrt(disc)
        bb, cc = np.nonzero((disc >= 0) & (t > 1e-12))
        tt = t[bb, cc]
        hx = o[0] + tt * d[bb, 0] - c[cc, 0]
        hy = o[1] + tt * d[bb, 1] - c[cc, 1]
        out_b.append(bb)
        out_o.append(len(seg) + cc)
        out_t.append(tt)
        out_u.append(np.arctan2(hy, hx))
    if not out_b:
        z = np.zeros(0)
        return z.astype(np.int64), z.astype(np.int64), z, z
    return (
        np.concatenate(out_b),
        np.concatenate(out_o).astype(np.int64),
        np.concatenate(out_t),
        np.concatenate(out_u),
    )


def segments_intersect(a: np.ndarray, b: np.ndarray, segments: np.ndarray) -> int:
    """Index of the first of ``segments (S, 4)`` that the segment ``a -> b`` crosses, or -1."""
    if len(segments) == 0:
        return -1
    p, r = np.asarray(a, float), np.asarray(b, float) - np.asarray(a, float)
    q, s = segments[:, :2], segments[:, 2:] - segments[:, :2]
    den = r[0] * s[:, 1] - r[1] * s[:, 0]
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[:, 0] * s[:, 1] - qp[:, 1] * s[:, 0]) / den
        u = (qp[:, 0] * r[1] - qp[:, 1] * r[0]) / den
    ok = (den != 0) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    idx = np.flatnonzero(ok)
    return int(idx[0]) if idx.size else -1
