"""Contract for :class:`robopercept.types.CameraModel` implementations."""

from __future__ import annotations

import numpy as np

from robopercept.types.protocols import CameraModel

__all__ = ["check_camera_model"]


def check_camera_model(
    camera: CameraModel, n: int = 2000, seed: int = 0, atol_px: float = 1e-6
) -> None:
    """Assert the round trips every camera model must satisfy on random in-image pixels.

    - ``project(unproject(uv, d)) == uv`` to ``atol_px`` for depths 0.1-50 m, all marked valid;
    - ``bearing`` returns unit rays pointing forward (z > 0) that project back onto ``uv``;
    - points behind the camera are invalid; empty input gives empty output.
    """
    assert isinstance(camera, CameraModel), (
        f"{type(camera).__name__} does not implement CameraModel"
    )
    rng = np.random.default_rng(seed)
    w, h = camera.size
    uv = np.stack([rng.uniform(0, w - 1, n), rng.uniform(0, h - 1, n)], axis=1)
    depth = rng.uniform(0.1, 50.0, n)
    p = camera.unproject(uv, depth)
    assert p.shape == (n, 3)
    np.testing.assert_allclose(p[:, 2], depth, rtol=1e-12)
    uv2, valid = camera.project(p)
    assert valid.all(), f"{int((~valid).sum())} in-image pixels reprojected as invalid"
    err = np.abs(uv2 - uv).max()
    assert err < atol_px, f"project(unproject(uv)) differs from uv by {err:.3g} px"
    rays = camera.bearing(uv)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    assert np.all(rays[:, 2] > 0)
    uv3, _ = camera.project(rays * 3.0)
    assert np.abs(uv3 - uv).max() < atol_px
    behind = p * np.array([1.0, 1.0, -1.0])
    _, vb = camera.project(behind)
    assert not vb.any(), "points behind the camera must be invalid"
    e_uv, e_valid = camera.project(np.zeros((0, 3)))
    assert e_uv.shape == (0, 2) and e_valid.shape == (0,)
