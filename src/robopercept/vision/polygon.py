"""Mask outlines as polygons: Douglas-Peucker simplification and sub-pixel quadrilaterals.

:func:`simplify_mask` reduces a mask's outer contour to a polygon (to a given vertex count by
searching the Douglas-Peucker tolerance). :func:`quad_from_mask` then fits a straight line to
every side of a four-sided outline (total least squares over the side's boundary pixels, the
ends near the corners left out) and intersects neighbouring sides: corners to a fraction of a
pixel where the vertices of a pixel contour are only good to a pixel or two.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError

__all__ = ["order_clockwise", "quad_from_mask", "simplify_mask"]


def _outer_contour(mask: np.ndarray) -> np.ndarray:
    import cv2

    m = np.asarray(mask)
    if m.ndim != 2:
        raise InvalidInputError(f"mask: expected (H, W), got shape {m.shape}")
    cnts, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cnts:
        raise InvalidInputError("mask: empty (no pixel set)")
    return max(cnts, key=cv2.contourArea).reshape(-1, 2)


def simplify_mask(
    mask: np.ndarray, vertices: int | None = None, epsilon: float = 2.0
) -> np.ndarray:
    """The mask's largest outer contour as a closed polygon ``(K, 2)`` px (x, y).

    With ``vertices`` the Douglas-Peucker tolerance is searched (0.5 px to a tenth of the
    perimeter) for the smallest one giving that many vertices; None uses ``epsilon`` px.
    Returns the polygon nearest to ``vertices`` when no tolerance gives it exactly.
    """
    import cv2

    c = _outer_contour(mask).astype(np.int32).reshape(-1, 1, 2)
    if vertices is None:
        return cv2.approxPolyDP(c, float(epsilon), True).reshape(-1, 2).astype(np.float64)
    lo, hi = 0.5, max(1.0, 0.1 * cv2.arcLength(c, True))
    best = cv2.approxPolyDP(c, hi, True)
    for _ in range(30):  # bisection: the vertex count falls as the tolerance grows
        mid = 0.5 * (lo + hi)
        p = cv2.approxPolyDP(c, mid, True)
        if len(p) > vertices:
            lo = mid
        else:
            hi, best = mid, p
    return best.reshape(-1, 2).astype(np.float64)


def order_clockwise(points: np.ndarray) -> np.ndarray:
    """``points (K, 2)`` in image-clockwise order (y down), starting nearest the top-left."""
    p = np.asarray(points, float)
    c = p.mean(0)
    ang = np.arctan2(p[:, 1] - c[1], p[:, 0] - c[0])
    p = p[np.argsort(ang)]  # increasing angle is clockwise on screen (y down)
    start = int(np.argmin(p.sum(1)))
    return np.roll(p, -start, axis=0)


def quad_from_mask(
    mask: np.ndarray, trim: float = 0.15, camera: PinholeCamera | None = None
) -> tuple[np.ndarray, float]:
    """Sub-pixel corners ``(4, 2)`` px of a four-sided mask and the RMS line-fit residual (px).

    Corners are clockwise from the top-left; each side is a total-least-squares line through
    the boundary pixels of its middle ``1 - 2 trim`` (pixel centres shifted half a pixel
    outwards, to the region's edge). With a ``camera`` the sides are fitted where they are
    straight, in undistorted pixels, and the corners returned in the (distorted) image.
    Raises :class:`InvalidInputError` for an empty mask or an outline without four sides.
    """
    c = _outer_contour(mask).astype(np.float64)
    quad = order_clockwise(simplify_mask(mask, 4))
    if len(quad) != 4:
        raise InvalidInputError(f"mask: its outline does not reduce to 4 sides ({len(quad)})")
    if camera is not None and camera.has_distortion:

        def und(p: np.ndarray) -> np.ndarray:
            return camera.undistort_points(p)[0]

        corners, rms = _fit_quad(c, quad, trim, und)
        K = camera.K
        nxy = np.c_[(corners[:, 0] - K[0, 2]) / K[0, 0], (corners[:, 1] - K[1, 2]) / K[1, 1]]
        uv, _ = camera.project(np.c_[nxy, np.ones(4)])
        return uv, rms
    return _fit_quad(c, quad, trim, None)


def _fit_quad(
    c: np.ndarray, quad: np.ndarray, trim: float, und: Callable[[np.ndarray], np.ndarray] | None
) -> tuple[np.ndarray, float]:
    """Lines through each side's boundary points (moved half a pixel outwards), intersected.

    With ``und`` the points are mapped by it (undistorted) before the lines are fitted, and
    the corners are returned in that space.
    """
    # boundary pixels -> the region's edge: half a pixel outwards, away from the centroid
    cen = c.mean(0)
    lines, res = [], []
    for k in range(4):
        a, b = quad[k], quad[(k + 1) % 4]
        d = b - a
        length = float(np.hypot(*d))
        u = d / max(length, 1e-12)
        n = np.array([u[1], -u[0]])
        if n @ (a - cen) < 0:
            n = -n
        s = (c - a) @ u
        off = np.abs((c - a) @ n)
        sel = (s > trim * length) & (s < (1 - trim) * length) & (off < max(3.0, 0.1 * length))
        pts = c[sel] + 0.5 * n
        if len(pts) < 2:
            pts = np.array([a, b])
        if und is not None:
            pts = und(pts)
        m = pts.mean(0)
        _, sv, vt = np.linalg.svd(pts - m, full_matrices=False)
        dirv = vt[0]
        lines.append((m, dirv))
        res.append(sv[-1] ** 2 / max(len(pts), 1) if len(sv) > 1 else 0.0)
    out = np.empty((4, 2))
    for k in range(4):
        (p1, d1), (p2, d2) = lines[k - 1], lines[k]
        A = np.column_stack([d1, -d2])
        if abs(np.linalg.det(A)) < 1e-9:
            out[k] = quad[k] if und is None else und(quad[k : k + 1])[0]
            continue
        t = np.linalg.solve(A, p2 - p1)
        out[k] = p1 + t[0] * d1
    return out, float(np.sqrt(np.mean(res)))
