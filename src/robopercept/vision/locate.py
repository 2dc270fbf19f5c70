"""3-D object localization from a detection's mask and a calibrated pinhole camera.

Two ways to get metric 3-D points of a detected object: back-projecting its mask pixels with a
depth image (RGB-D), or, without depth, intersecting the rays of the mask's lowest pixel per
column with the floor plane (the object stands on the floor, so its bottom edge lies on it).
:func:`front_face_centre` turns either point set into the centre of the object's face towards
the camera when the face's outward normal is known (e.g. from the map: products face the aisle).
"""

from __future__ import annotations

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3

__all__ = ["floor_contact_points", "front_face_centre", "mask_points"]


def _mask(mask: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    m = np.asarray(mask)
    w, h = camera.size
    if m.dtype != bool or m.shape != (h, w):
        raise InvalidInputError(
            f"mask: expected a ({h}, {w}) bool mask for the {w}x{h} camera, got {m.dtype} {m.shape}"
        )
    return m


def mask_points(
    mask: np.ndarray, depth: np.ndarray, camera: PinholeCamera, world_T_camera: SE3
) -> np.ndarray:
    """World points ``(N, 3)`` m of the mask's pixels with a finite positive depth.

    ``depth (H, W)`` is z along the optical axis, m.
    """
    m = _mask(mask, camera)
    d = np.asarray(depth, np.float64)
    if d.shape != m.shape:
        raise InvalidInputError(f"depth: expected shape {m.shape}, got {d.shape}")
    sel = m & np.isfinite(d) & (d > 0)
    v, u = np.nonzero(sel)
    if not len(u):
        return np.zeros((0, 3))
    pc = camera.unproject(np.column_stack([u, v]).astype(np.float64), d[v, u])
    return world_T_camera.act(pc)


def floor_contact_points(
    mask: np.ndarray, camera: PinholeCamera, world_T_camera: SE3, floor_z: float = 0.0
) -> np.ndarray:
    """World points ``(K, 3)`` where the rays through the mask's bottom edge meet the floor.

    The bottom edge is the mask's lowest pixel in each column (at the pixel's lower boundary),
    the floor the plane ``z = floor_z``. Columns whose lowest pixel is on the image's bottom
    row (the object is cut off there) or whose ray does not descend to the floor are dropped.
    """
    m = _mask(mask, camera)
    h = m.shape[0]
    cols = np.flatnonzero(m.any(0))
    if not len(cols):
        return np.zeros((0, 3))
    low = h - 1 - np.argmax(m[::-1, cols], axis=0)
    keep = low < h - 1
    u, v = cols[keep].astype(np.float64), low[keep] + 0.5
    if not len(u):
        return np.zeros((0, 3))
    rays = world_T_camera.rotation.act(camera.bearing(np.column_stack([u, v])))
    o = world_T_camera.translation
    down = rays[:, 2] < -1e-9
    s = (floor_z - o[2]) / np.where(down, rays[:, 2], -1.0)
    return (o + s[:, None] * rays)[down & (s > 0)]


def front_face_centre(
    points: np.ndarray, normal: np.ndarray, percentile: float = 2.0, band: float = 0.05
) -> tuple[np.ndarray, int]:
    """Centre ``(2,)`` (x, y m) of an object's front face from its points ``(N, 2|3)`` and the face's outward unit normal ``(2,)`` in the floor plane.

    The face's points are those within ``band`` m behind the ``100 - percentile`` quantile along
    the normal (points further back, e.g. rays past a far corner that never touched the floor,
    are not); the face lies at their median along the normal and its centre midway between their
    ``percentile`` and ``100 - percentile`` quantiles across it. Returns the centre and the
    number of face points.
    """
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise InvalidInputError(f"points: expected (N, 2) or (N, 3), got shape {p.shape}")
    n = np.asarray(normal, np.float64).reshape(-1)
    if n.shape != (2,) or not np.isfinite(n).all() or np.linalg.norm(n) < 1e-9:
        raise InvalidInputError(f"normal: expected a non-zero (2,) vector, got {normal!r}")
    n = n / np.linalg.norm(n)
    if len(p) == 0:
        return np.full(2, np.nan), 0
    t = np.array([-n[1], n[0]])
    a, b = p[:, :2] @ n, p[:, :2] @ t
    near = a >= np.percentile(a, 100.0 - percentile) - band
    front = np.median(a[near])  # the face's points, not the noisiest of them
    across = b[near]
    lo, hi = np.percentile(across, [percentile, 100.0 - percentile])
    return front * n + 0.5 * (lo + hi) * t, int(near.sum())
