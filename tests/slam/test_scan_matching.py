"""Scan matching on simulated scans with known motion."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.slam.scan_matching import (
    LikelihoodField,
    compose,
    correlative_match,
    icp_point_to_line,
    relative,
    transform_points,
)


def _room(rng: np.random.Generator) -> np.ndarray:
    """Wall points of a 10 x 6 m room with a pillar, 1 cm apart."""
    t = np.arange(0, 1, 0.001)
    walls = [
        np.column_stack([10 * t, 0 * t]),
        np.column_stack([10 * t, 0 * t + 6]),
        np.column_stack([0 * t, 6 * t]),
        np.column_stack([0 * t + 10, 6 * t]),
        np.column_stack([3 + 0.5 * np.cos(2 * np.pi * t), 2 + 0.5 * np.sin(2 * np.pi * t)]),
        np.column_stack([6 + 2 * t, 4 + 0 * t]),
    ]
    return np.vstack(walls)


def _scan(world: np.ndarray, pose: np.ndarray, rng, noise: float = 0.01) -> np.ndarray:
    """Nearest wall point per 1-degree beam, seen from ``pose``, in the laser frame."""
    local = relative(
        np.broadcast_to(pose, (len(world), 3)), np.column_stack([world, np.zeros(len(world))])
    )[:, :2]
    ang = np.arctan2(local[:, 1], local[:, 0])
    rng_ = np.hypot(local[:, 0], local[:, 1])
    bins = np.floor((ang + np.pi) / np.radians(1)).astype(int)
    best = {}
    for b, r, p in zip(bins, rng_, local, strict=True):
        if b not in best or r < best[b][0]:
            best[b] = (r, p)
    pts = np.array([v[1] for v in best.values()])
    return pts + rng.normal(0, noise, pts.shape)


@pytest.mark.parametrize("seed", range(5))
def test_correlative_and_icp_recover_the_motion(seed: int) -> None:
    rng = np.random.default_rng(seed)
    world = _room(rng)
    p0 = np.array([5.0, 3.0, 0.3])
    motion = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)])
    p1 = compose(p0, motion)
    ref = transform_points(p0, _scan(world, p0, rng))
    cur = _scan(world, p1, rng)
    prior = p1 + np.array([0.1, -0.08, 0.05])  # odometry error
    f = LikelihoodField(ref, resolution=0.05, sigma=0.05)
    m = correlative_match(f, cur, prior, window_xy=0.3, window_theta=0.25)
    e = relative(p1, m.pose)
    assert m.status == "ok" and m.score > 0.7
    assert np.hypot(e[0], e[1]) < 0.02 and abs(e[2]) < np.radians(0.5)
    assert np.all(np.linalg.eigvalsh(m.covariance) > 0)
    i = icp_point_to_line(ref, cur, prior)
    e = relative(p1, i.pose)
    assert i.status == "ok" and np.hypot(e[0], e[1]) < 0.02 and abs(e[2]) < np.radians(0.5)


def test_failure_is_reported() -> None:
    rng = np.random.default_rng(0)
    world = _room(rng)
    p0 = np.array([5.0, 3.0, 0.0])
    ref = transform_points(p0, _scan(world, p0, rng))
    f = LikelihoodField(ref)
    junk = rng.uniform(-20, 20, (100, 2))  # a scan of nothing in this map
    assert correlative_match(f, junk, np.array([5.0, 3, 0])).status != "ok"
    assert correlative_match(f, junk[:3], np.zeros(3)).status == "failed"


def test_compiled_bilinear_equals_the_numpy_field(monkeypatch) -> None:
    """The numba look-up (``robopercept[fast]``) gives the numpy path's values and gradients,
    inside the map, on its border and far outside it (clipped to the zero padding)."""
    from robopercept.core.jit import use_numba
    from robopercept.slam import scan_matching as sm

    if not use_numba():
        pytest.skip("numba not installed ([fast] extra)")
    rng = np.random.default_rng(3)
    field = LikelihoodField(_room(rng), resolution=0.05)
    xy = np.concatenate([rng.uniform(-4, 14, (4000, 2)), [[10.0, 6.0], [-100.0, 3.0]]])
    xy = xy.reshape(2, -1, 2)
    val, grad = field.bilinear(xy)
    assert val.shape == (2, 2001) and grad.shape == (2, 2001, 2)
    monkeypatch.setenv("ROBOPERCEPT_NO_NUMBA", "1")
    sm._bilinear_kernel.cache_clear()
    try:
        ref_val, ref_grad = field.bilinear(xy)
    finally:
        sm._bilinear_kernel.cache_clear()
    np.testing.assert_allclose(val, ref_val, atol=1e-12)
    np.testing.assert_allclose(grad, ref_grad, atol=1e-9)
    assert val.max() > 0.9 and np.any(val == 0.0)  # near walls and outside the padding
