"""Instance images of boxes: an exact z-buffer by ray-box intersection, for model matching.

Model-based analysis compares what a box model predicts with what a segmenter saw, pixel by
pixel; the predicted instance image must follow occlusion exactly (a block hides the one behind
it) but needs no shading. Each box is intersected with the rays of the pixels of its projected
bounding rectangle only (slab test in the box's frame), so the cost scales with the boxes'
image area, not with the image. The camera is an ideal pinhole ``K``: undistort observations
first (:func:`undistort_labels`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError

__all__ = ["box_corners", "box_labels", "box_window", "undistort_labels"]

_SIGNS = np.array(
    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64
)


def box_corners(camera_T_box: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Camera-frame corners ``(M, 8, 3)`` of boxes ``camera_T_box (M, 4, 4)``, ``half (M, 3)`` m."""
    local = _SIGNS[None] * half[:, None, :]
    return np.einsum("mij,mkj->mki", camera_T_box[:, :3, :3], local) + camera_T_box[:, None, :3, 3]


def box_labels(
    camera_T_box: np.ndarray,
    half: np.ndarray,
    K: np.ndarray,
    size: tuple[int, int],
    near: float = 0.01,
    roi: tuple[int, int, int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Instance image and depth of boxes seen by an ideal pinhole camera.

    Parameters
    ----------
    camera_T_box : (M, 4, 4) array
        Box poses in the camera frame (x right, y down, z forward), m.
    half : (M, 3) array
        Half extents along each box's axes, m (a box with a zero extent is skipped).
    K : (3, 3) array
        Intrinsics (no distortion).
    size : (int, int)
        Image (width, height), px.
    near : float
        Boxes with a corner nearer than this (m) are skipped.
    roi : (x0, y0, x1, y1), optional
        Only this pixel rectangle is computed (the rest stays empty).

    Returns
    -------
    labels : (H, W) int32 array
        ``j + 1`` where box ``j`` is the nearest surface, 0 elsewhere.
    depth : (H, W) array
        Camera-frame z of that surface, m (inf where no box).
    """
    T = np.asarray(camera_T_box, np.float64)
    half = np.asarray(half, np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or half.shape != (len(T), 3):
        raise InvalidInputError(
            f"box_labels: expected camera_T_box (M, 4, 4) and half (M, 3); got {T.shape}, {half.shape}"
        )
    W, H = int(size[0]), int(size[1])
    x0, y0, x1, y1 = (0, 0, W, H) if roi is None else (int(r) for r in roi)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
    labels = np.zeros((H, W), np.int32)
    depth = np.full((H, W), np.inf)
    if x1 > x0 and y1 > y0:
        lw, dw = box_window(T, half, K, (x0, y0, x1, y1), near)
        labels[y0:y1, x0:x1] = lw
        depth[y0:y1, x0:x1] = dw
    return labels, depth


def _cast_kernel() -> Callable[..., None] | None:
    """The compiled :func:`robopercept.pose._box_kernels.cast_boxes`, or None without numba."""
    from robopercept.core.jit import optional_kernel

    return optional_kernel("robopercept.pose._box_kernels", "cast_boxes")


def box_window(
    camera_T_box: np.ndarray,
    half: np.ndarray,
    K: np.ndarray,
    window: tuple[int, int, int, int],
    near: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`box_labels` of the pixel rectangle ``window = (x0, y0, x1, y1)`` only.

    Returns ``labels (y1 - y0, x1 - x0)`` and ``depth`` of that window.
    """
    T = np.asarray(camera_T_box, np.float64)
    rx0, ry0, rx1, ry1 = (int(v) for v in window)
    labels = np.zeros((ry1 - ry0, rx1 - rx0), np.int32)
    depth = np.full((ry1 - ry0, rx1 - rx0), np.inf)
    if len(T) == 0:
        return labels, depth
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    corners = box_corners(T, half)
    z = corners[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = fx * corners[..., 0] / z + cx
        v = fy * corners[..., 1] / z + cy
    x0s = np.maximum(np.floor(u.min(1)), rx0)
    x1s = np.minimum(np.ceil(u.max(1)) + 1, rx1)
    y0s = np.maximum(np.floor(v.min(1)), ry0)
    y1s = np.minimum(np.ceil(v.max(1)) + 1, ry1)
    todo = (z.min(1) > near) & np.all(half > 0, axis=1) & (x1s > x0s) & (y1s > y0s)
    kernel = _cast_kernel()
    if kernel is not None and todo.any():
        idx = np.flatnonzero(todo)
        R = np.ascontiguousarray(T[idx, :3, :3])
        o = np.array([-(T[j, :3, :3].T @ T[j, :3, 3]) for j in idx]).reshape(-1, 3)
        rect = np.column_stack([x0s[idx], x1s[idx], y0s[idx], y1s[idx], idx + 1.0]).astype(np.int64)
        K4 = np.array([fx, fy, cx, cy], dtype=np.float64)
        kernel(
            R,
            o,
            np.ascontiguousarray(half[idx], dtype=np.float64),
            rect,
            K4,
            np.array([rx0, ry0], np.int64),
            float(near),
            labels,
            depth,
        )
        return labels, depth
    for j in np.flatnonzero(todo):
        x0, x1, y0, y1 = int(x0s[j]), int(x1s[j]), int(y0s[j]), int(y1s[j])
        xs = (np.arange(x0, x1, dtype=np.float64) - cx) / fx
        ys = (np.arange(y0, y1, dtype=np.float64) - cy) / fy
        R, t = T[j, :3, :3], T[j, :3, 3]
        o = -(R.T @ t)  # the camera centre in the box frame
        # ray directions (x, y, 1) in the box frame, separably: d = R^T [x, y, 1]
        d = (
            R[0][None, None, :] * xs[None, :, None]
            + R[1][None, None, :] * ys[:, None, None]
            + R[2][None, None, :]
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t1 = (-half[j] - o) * inv
            t2 = (half[j] - o) * inv
        # fmax/fmin skip the NaN of a ray exactly parallel to a face through it
        tmin = np.fmax.reduce(np.fmin(t1, t2), axis=2)
        tmax = np.fmin.reduce(np.fmax(t1, t2), axis=2)
        hit = (tmax >= tmin) & (tmin > near)
        sub = depth[y0 - ry0 : y1 - ry0, x0 - rx0 : x1 - rx0]
        closer = hit & (tmin < sub)
        sub[closer] = tmin[closer]
        labels[y0 - ry0 : y1 - ry0, x0 - rx0 : x1 - rx0][closer] = j + 1
    return labels, depth


def undistort_labels(labels: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    """An instance image of ``camera`` resampled (nearest) to its ideal pinhole image (same K)."""
    if not camera.has_distortion:
        return labels
    import cv2

    m1, m2 = cv2.initUndistortRectifyMap(
        camera.K, camera.dist, None, camera.K, camera.size, cv2.CV_32FC1
    )
    out = cv2.remap(labels.astype(np.float32), m1, m2, cv2.INTER_NEAREST, borderValue=0)
    return out.astype(labels.dtype)
