"""Contract for :class:`robopercept.types.CameraModel` implementations."""

from __future__ import annotations

import numpy as np

from robopercept.types.protocols import CameraModel

__all__ = ["check_camera_model"]


def _fd(f, x: np.ndarray, step: float) -> np.ndarray:
    """Central finite differences of ``f: (..., ) -> (N, 2)`` w.r.t. each entry of ``x``."""
    cols = []
    for k in range(len(x)):
        d = np.zeros_like(x)
        d[k] = step * max(1.0, abs(x[k]))
        cols.append((f(x + d) - f(x - d)) / (2 * d[k]))
    return np.stack(cols, axis=-1)


def check_camera_model(
    camera: CameraModel, n: int = 2000, seed: int = 0, atol_px: float = 1e-6
) -> None:
    """Assert the contract every camera model must satisfy on random in-image pixels.

    - ``unproject(uv, depth)`` takes depth along the optical axis ``z`` (the one convention):
      the points have ``z == depth`` and ``project`` returns ``uv`` to ``atol_px``, valid; pixels
      without a forward ray (outside a fisheye's or mirror's image circle) give NaN, and at least
      30 % of the image has rays;
    - ``bearing`` returns unit rays that project back onto ``uv``;
    - a point on the backward optical axis is invalid; empty input gives empty output;
    - when the model has ``project_jacobians``, its point and intrinsics Jacobians equal central
      finite differences (relative 1e-5; ``with_intrinsics`` rebuilds the camera).
    """
    assert isinstance(camera, CameraModel), (
        f"{type(camera).__name__} does not implement CameraModel"
    )
    rng = np.random.default_rng(seed)
    w, h = camera.size
    uv = np.stack([rng.uniform(0, w - 1, n), rng.uniform(0, h - 1, n)], axis=1)
    rays = camera.bearing(uv)
    assert rays.shape == (n, 3)
    fwd = np.isfinite(rays).all(axis=1) & (np.nan_to_num(rays[:, 2]) > 1e-6)
    assert fwd.mean() >= 0.3, f"only {fwd.mean():.0%} of the image has forward rays"
    depth = rng.uniform(0.1, 50.0, n)
    p = camera.unproject(uv, depth)
    assert p.shape == (n, 3)
    assert np.all(np.isnan(p[~fwd]) | ~np.isfinite(rays[~fwd]).all(axis=1)[:, None])
    uv, depth, p, rays = uv[fwd], depth[fwd], p[fwd], rays[fwd]
    np.testing.assert_allclose(p[:, 2], depth, rtol=1e-12)
    uv2, valid = camera.project(p)
    assert valid.all(), f"{int((~valid).sum())} in-image pixels reprojected as invalid"
    err = np.abs(uv2 - uv).max()
    assert err < atol_px, f"project(unproject(uv)) differs from uv by {err:.3g} px"
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    uv3, _ = camera.project(rays * 3.0)
    assert np.abs(uv3 - uv).max() < atol_px
    _, vb = camera.project(np.array([[0.0, 0.0, -2.0], [1e-9, 0.0, -5.0]]))
    assert not vb.any(), "points on the backward optical axis must be invalid"
    e_uv, e_valid = camera.project(np.zeros((0, 3)))
    assert e_uv.shape == (0, 2) and e_valid.shape == (0,)
    if hasattr(camera, "project_jacobians"):
        q = p[:200]
        _, _, Jp, Ji = camera.project_jacobians(q)  # type: ignore[attr-defined]
        assert Jp.shape == (len(q), 2, 3) and Ji.shape[:2] == (len(q), 2)
        for i in range(len(q)):
            num = _fd(lambda x, i=i: camera.project(x[None])[0][0], q[i], 1e-6)
            np.testing.assert_allclose(Jp[i], num, rtol=1e-5, atol=1e-5 * np.abs(num).max())
        x0 = camera.intrinsics  # type: ignore[attr-defined]
        assert Ji.shape[2] == len(x0) == len(camera.intrinsic_names)  # type: ignore[attr-defined]
        num = _fd(lambda v: camera.with_intrinsics(v).project(q)[0], x0, 1e-7)  # type: ignore[attr-defined]
        names = camera.intrinsic_names  # type: ignore[attr-defined]
        for k, name in enumerate(names):
            scale = np.abs(num[..., k]).max() + 1e-9
            gap = np.abs(Ji[..., k] - num[..., k]).max()
            assert gap <= 1e-5 * scale, (
                f"d uv / d {name}: analytic Jacobian differs from finite differences by {gap:.3g}"
            )
