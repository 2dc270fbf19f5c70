"""Unified (Mei) catadioptric camera model: a unit sphere, a projection centre shifted by
``xi`` along the axis, Brown radial-tangential distortion ``(k1, k2, p1, p2)`` and ``K``.

The same model and parameter order as OpenCV's ``cv2.omnidir`` (checked in the tests), in
numpy, with validity masks and panorama unwarping maps built from the calibrated model.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robopercept.camera.distortion import undistort
from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_points

__all__ = ["UnifiedCamera"]


class UnifiedCamera:
    """``K (3, 3)`` (with skew), mirror parameter ``xi`` >= 0, ``D = (k1, k2, p1, p2)``,
    ``size = (width, height)`` px."""

    def __init__(self, K: Any, xi: float, D: Any, size: tuple[int, int]) -> None:
        self.K = np.asarray(K, dtype=np.float64).reshape(3, 3)
        self.xi = float(np.ravel(xi)[0])
        self.D = np.asarray(D, dtype=np.float64).reshape(-1)
        if self.D.shape != (4,):
            raise InvalidInputError(f"D: expected (k1, k2, p1, p2), got shape {self.D.shape}")
        if not np.isfinite(self.xi) or self.xi < 0:
            raise InvalidInputError(f"xi: expected a finite value >= 0, got {self.xi}")
        self.size = (int(size[0]), int(size[1]))
        self._dist5 = np.r_[self.D, 0.0]

    def project(self, points_cam: Any) -> tuple[np.ndarray, np.ndarray]:
        """``(N, 3)`` camera-frame points -> ``uv (N, 2)`` px and ``valid (N,)`` (in front of the
        shifted centre and inside the image)."""
        p = as_points(points_cam, "points_cam", 3)
        n = np.linalg.norm(p, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = p / n[:, None]
            zs = s[:, 2] + self.xi
            x, y = s[:, 0] / zs, s[:, 1] / zs
        k1, k2, p1, p2 = self.D
        r2 = x * x + y * y
        rad = 1 + k1 * r2 + k2 * r2 * r2
        xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        K = self.K
        uv = np.column_stack([K[0, 0] * xd + K[0, 1] * yd + K[0, 2], K[1, 1] * yd + K[1, 2]])
        w, h = self.size
        with np.errstate(invalid="ignore"):
            valid = (n > 0) & (zs > 1e-9) & (uv[:, 0] >= -0.5) & (uv[:, 0] < w - 0.5)
            valid &= (uv[:, 1] >= -0.5) & (uv[:, 1] < h - 0.5)
        return uv, valid

    def bearing(self, uv: Any) -> np.ndarray:
        """``uv (N, 2)`` px -> unit rays ``(N, 3)`` (NaN where the pixel has no ray)."""
        q = as_points(uv, "uv", 2)
        K = self.K
        yd = (q[:, 1] - K[1, 2]) / K[1, 1]
        xd = (q[:, 0] - K[0, 2] - K[0, 1] * yd) / K[0, 0]
        x, y, ok = undistort(xd, yd, self._dist5)
        r2 = x * x + y * y
        with np.errstate(invalid="ignore"):
            disc = 1.0 + (1.0 - self.xi**2) * r2
            f = (self.xi + np.sqrt(disc)) / (r2 + 1.0)
        rays = np.column_stack([f * x, f * y, f - self.xi])
        rays[~ok | ~(disc >= 0)] = np.nan
        return rays

    def unproject(self, uv: Any, depth: Any) -> np.ndarray:
        """Points at distance ``depth`` (m, along the ray from the sphere centre)."""
        return self.bearing(uv) * np.reshape(np.asarray(depth, dtype=np.float64), (-1, 1))

    def panorama_maps(
        self, width: int = 720, elevations: Any = None, height: int = 120
    ) -> tuple[np.ndarray, np.ndarray]:
        """``cv2.remap`` maps ``(height, width)`` float32 for a cylindrical panorama: column
        ``j`` is azimuth ``-pi + 2 pi j / width`` about the optical axis (atan2 of the camera
        frame's y and x), row ``i`` elevation ``elevations[i]`` rad from the axis' normal plane
        (default: -0.6 .. 0.6, top row highest). Pixels with no ray map to -1."""
        az = -np.pi + 2 * np.pi * np.arange(width) / width
        el = (
            np.linspace(0.6, -0.6, height)
            if elevations is None
            else np.asarray(elevations, dtype=np.float64)
        )
        A, E = np.meshgrid(az, el)
        # the mirror looks along +z: a horizontal ray has z ~ 0; elevation tilts it to -z (away)
        rays = np.stack(
            [np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), -np.sin(E)], axis=-1
        ).reshape(-1, 3)
        uv, ok = self.project(rays)
        uv[~ok] = -1.0
        m = uv.reshape(len(el), width, 2).astype(np.float32)
        return m[..., 0], m[..., 1]

    def to_dict(self) -> dict[str, Any]:
        return {"K": self.K.tolist(), "xi": self.xi, "D": self.D.tolist(), "size": list(self.size)}
