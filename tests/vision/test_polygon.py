"""Mask outlines: Douglas-Peucker to a vertex count, sub-pixel quadrilateral corners."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.vision.polygon import order_clockwise, quad_from_mask, simplify_mask


def convex_mask(q: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Pixels whose centres lie inside the convex polygon ``q`` (the exact raster of it)."""
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    a, b = q, np.roll(q, -1, axis=0)
    d1, d2 = q[1] - q[0], q[2] - q[0]
    sgn = np.sign(d1[0] * d2[1] - d1[1] * d2[0])
    inside = np.ones(shape, bool)
    for p0, p1 in zip(a, b, strict=True):
        inside &= sgn * ((p1[0] - p0[0]) * (yy - p0[1]) - (p1[1] - p0[1]) * (xx - p0[0])) >= 0
    return inside


def _random_quads(n: int, seed: int, scale: float = 1.0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        c = rng.uniform(60, 100, 2)
        w, h = rng.uniform(12, 60) * scale, rng.uniform(10, 30) * scale
        a = rng.uniform(-0.5, 0.5)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        q = c + (np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2) @ R.T
        yield q + rng.normal(0, 1.5, q.shape)


def test_quad_corners_are_sub_pixel() -> None:
    """200 random convex quads (sides 10-60 px): median corner error 0.21 px, p90 0.53 px
    (the DP vertices alone are only good to a pixel or two)."""
    errs, dp = [], []
    for q in _random_quads(200, 0):
        m = convex_mask(q, (160, 160))
        corners, rms = quad_from_mask(m)
        errs.append(np.linalg.norm(corners[:, None] - q[None], axis=2).min(1))
        v = simplify_mask(m, 4)
        dp.append(np.linalg.norm(v[:, None] - q[None], axis=2).min(1))
        assert rms < 0.5
    errs, dp = np.concatenate(errs), np.concatenate(dp)
    assert np.median(errs) <= 0.25 and np.percentile(errs, 90) <= 0.6, np.median(errs)
    assert np.median(dp) > 2 * np.median(errs)


def test_quad_corners_under_lens_distortion() -> None:
    """A rectangle seen through a lens with k1 = -0.3: its sides are curves in the image;
    fitted where they are straight (undistorted) the corners are 3x closer."""
    cam = PinholeCamera([[300, 0, 160], [0, 300, 120], [0, 0, 1]], [-0.3, 0, 0, 0, 0], (320, 240))
    obj = np.array([[-0.3, -0.2, 1.0], [0.35, -0.2, 1.0], [0.35, 0.25, 1.0], [-0.3, 0.25, 1.0]])
    # the distorted outline, densely sampled along each straight 3-D side
    t = np.linspace(0, 1, 400)[:, None]
    pts = np.concatenate([obj[k] + t * (obj[(k + 1) % 4] - obj[k]) for k in range(4)])
    uv, _ = cam.project(pts)
    import cv2

    m = np.zeros((240, 320), np.uint8)
    cv2.fillPoly(m, [np.round(uv * 64).astype(np.int32)], 1, shift=6)
    truth, _ = cam.project(obj)
    plain, _ = quad_from_mask(m > 0)
    lens, _ = quad_from_mask(m > 0, camera=cam)
    e_plain = np.linalg.norm(order_clockwise(plain) - order_clockwise(truth), axis=1).max()
    e_lens = np.linalg.norm(order_clockwise(lens) - order_clockwise(truth), axis=1).max()
    assert e_lens < 1.0 and e_lens * 3 < e_plain, (e_lens, e_plain)


def test_simplify_to_a_vertex_count_and_bad_masks() -> None:
    m = np.zeros((100, 100), bool)
    hexagon = np.array(
        [[50 + 30 * np.cos(a), 50 + 30 * np.sin(a)] for a in np.arange(6) * np.pi / 3]
    )
    m |= convex_mask(hexagon, m.shape)
    assert len(simplify_mask(m, 6)) == 6 and len(simplify_mask(m, 4)) <= 4
    with pytest.raises(InvalidInputError, match="empty"):
        quad_from_mask(np.zeros((10, 10), bool))
    with pytest.raises(InvalidInputError, match=r"\(H, W\)"):
        simplify_mask(np.zeros((2, 3, 4), bool))
