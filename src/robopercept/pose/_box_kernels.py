"""Compiled box ray casting for :func:`robopercept.pose.boxes.box_window` (``robopercept[fast]``).

The tower fit renders candidate towers inside least squares with finite-difference Jacobians:
thousands of :func:`box_window` calls, each ~30 full-window numpy temporaries per box. This loop
does the same slab test per pixel in one pass: the same float64 operations in the same order
(``fmin`` / ``fmax`` skip the NaN of a ray parallel to a face through it), so labels and depths
equal the numpy path's (tested). Compiled by :func:`robopercept.core.jit.compiled` on first use.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["cast_boxes"]


def cast_boxes(
    R: np.ndarray,
    o: np.ndarray,
    half: np.ndarray,
    rect: np.ndarray,
    K4: np.ndarray,
    origin: np.ndarray,
    near: float,
    labels: np.ndarray,
    depth: np.ndarray,
) -> None:
    """Nearest box surface per pixel, written into ``labels`` / ``depth`` (window-sized).

    Boxes ``j`` with rotations ``R (J, 3, 3)`` (box in camera), camera centres ``o (J, 3)`` in the
    box frames, half extents ``half (J, 3)``, pixel rectangles ``rect (J, 4)`` ``x0 x1 y0 y1``,
    ``K4 = (fx, fy, cx, cy)``, window origin ``(rx0, ry0)``; label ``rect``'s row index + 1 is
    written as ``labels``' value via ``rect[:, 4]`` (the caller's box index + 1).
    """
    fx, fy, cx, cy = K4[0], K4[1], K4[2], K4[3]
    rx0, ry0 = origin[0], origin[1]
    for j in range(R.shape[0]):
        x0, x1, y0, y1, lab = rect[j, 0], rect[j, 1], rect[j, 2], rect[j, 3], rect[j, 4]
        lo0, lo1, lo2 = -half[j, 0] - o[j, 0], -half[j, 1] - o[j, 1], -half[j, 2] - o[j, 2]
        hi0, hi1, hi2 = half[j, 0] - o[j, 0], half[j, 1] - o[j, 1], half[j, 2] - o[j, 2]
        for y in range(y0, y1):
            ys = (float(y) - cy) / fy
            for x in range(x0, x1):
                xs = (float(x) - cx) / fx
                d0 = R[j, 0, 0] * xs + R[j, 1, 0] * ys + R[j, 2, 0]
                d1 = R[j, 0, 1] * xs + R[j, 1, 1] * ys + R[j, 2, 1]
                d2 = R[j, 0, 2] * xs + R[j, 1, 2] * ys + R[j, 2, 2]
                # 1 / +-0 = +-inf as in numpy (numba raises on a zero divisor)
                i0 = 1.0 / d0 if d0 != 0.0 else math.copysign(math.inf, d0)
                i1 = 1.0 / d1 if d1 != 0.0 else math.copysign(math.inf, d1)
                i2 = 1.0 / d2 if d2 != 0.0 else math.copysign(math.inf, d2)
                a0, b0 = lo0 * i0, hi0 * i0
                a1, b1 = lo1 * i1, hi1 * i1
                a2, b2 = lo2 * i2, hi2 * i2
                # np.fmin / np.fmax: a NaN operand (0 * inf) yields the other one
                n0 = b0 if a0 != a0 else (a0 if (b0 != b0 or a0 <= b0) else b0)
                n1 = b1 if a1 != a1 else (a1 if (b1 != b1 or a1 <= b1) else b1)
                n2 = b2 if a2 != a2 else (a2 if (b2 != b2 or a2 <= b2) else b2)
                x0_ = b0 if a0 != a0 else (a0 if (b0 != b0 or a0 >= b0) else b0)
                x1_ = b1 if a1 != a1 else (a1 if (b1 != b1 or a1 >= b1) else b1)
                x2_ = b2 if a2 != a2 else (a2 if (b2 != b2 or a2 >= b2) else b2)
                tmin = n1 if n0 != n0 else (n0 if (n1 != n1 or n0 >= n1) else n1)
                tmin = n2 if tmin != tmin else (tmin if (n2 != n2 or tmin >= n2) else n2)
                tmax = x1_ if x0_ != x0_ else (x0_ if (x1_ != x1_ or x0_ <= x1_) else x1_)
                tmax = x2_ if tmax != tmax else (tmax if (x2_ != x2_ or tmax <= x2_) else x2_)
                if tmax >= tmin and tmin > near and tmin < depth[y - ry0, x - rx0]:
                    depth[y - ry0, x - rx0] = tmin
                    labels[y - ry0, x - rx0] = lab
