"""Fisheye camera: the Kannala–Brandt equidistant model of ``cv2.fisheye``.

A camera-frame point at angle ``theta`` from the optical axis is imaged at the distorted
radius ``theta_d = theta (1 + k1 theta² + k2 theta⁴ + k3 theta⁶ + k4 theta⁸)`` on the
normalised plane, in the direction of its azimuth: ``(xd, yd) = theta_d (X, Y) / hypot(X, Y)``,
then ``u = fx xd + cx``, ``v = fy yd + cy`` (no skew). ``theta = atan2(hypot(X, Y), Z)``, so
points up to (not beyond) 180° from the axis project; validity also requires ``theta`` below the
angle where ``theta_d(theta)`` stops increasing (there the image folds back).

Pixels are ``uv`` = (column, row), centre of the top-left pixel at (0, 0); ``unproject`` takes
depth along the optical axis ``z`` (m), like every camera model (docs/conventions.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from robopercept.camera._base import KCamera, check_K, check_principal_point, check_size
from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array, as_points

__all__ = ["FisheyeCamera"]


def _max_theta(D: np.ndarray) -> float:
    """Smallest angle in (0, pi] where d theta_d / d theta = 0 (pi when monotonic there)."""
    k1, k2, k3, k4 = D
    # 1 + 3 k1 s + 5 k2 s² + 7 k3 s³ + 9 k4 s⁴ with s = theta²
    c = np.array([9.0 * k4, 7.0 * k3, 5.0 * k2, 3.0 * k1, 1.0])
    c[np.abs(c) < 1e-150] = 0.0
    nz = np.flatnonzero(c)
    roots = np.roots(c[nz[0] :]) if len(nz) and nz[0] < 4 else np.array([])
    real = roots[np.abs(roots.imag) < 1e-12].real
    s = real[real > 0]
    return float(min(np.pi, np.sqrt(s.min()))) if s.size else float(np.pi)


class FisheyeCamera(KCamera):
    """``K (3, 3)`` (no skew), ``D = (k1, k2, k3, k4)``, ``size = (width, height)`` px.

    Same model and parameter order as ``cv2.fisheye`` (projection equal to
    ``cv2.fisheye.projectPoints`` to 1e-9 px, tested); vectorised over ``(N, ...)`` rows.
    """

    intrinsic_names = ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")
    distortion_model = "equidistant"

    def __init__(
        self,
        K: ArrayLike,
        D: ArrayLike = (0.0, 0.0, 0.0, 0.0),
        size: ArrayLike = (640, 480),
        name: str = "fisheye",
    ) -> None:
        D = as_array(np.ravel(np.asarray(D, dtype=np.float64)), "D")
        if D.shape != (4,):
            raise InvalidInputError(f"D: expected (k1, k2, k3, k4), got {len(D)} coefficients")
        self._K, self._D, self._size, self.name = check_K(K), D.copy(), check_size(size), str(name)
        check_principal_point(self._K, self._size)
        self._theta_max = _max_theta(self._D)

    # properties -----------------------------------------------------------------------------
    @property
    def D(self) -> np.ndarray:
        """``(k1, k2, k3, k4)``."""
        return self._D.copy()

    dist = D

    @property
    def intrinsics(self) -> np.ndarray:
        """``(fx, fy, cx, cy, k1, k2, k3, k4)`` (the order of :attr:`intrinsic_names`)."""
        return np.r_[self.fx, self.fy, self.cx, self.cy, self._D]

    def with_intrinsics(self, values: ArrayLike) -> FisheyeCamera:
        """The same camera with :attr:`intrinsics` replaced by ``values`` (8,)."""
        v = as_array(values, "values", shape=(8,))
        return FisheyeCamera(
            [[v[0], 0.0, v[2]], [0.0, v[1], v[3]], [0.0, 0.0, 1.0]], v[4:], self._size, self.name
        )

    @property
    def theta_max(self) -> float:
        """Largest angle from the optical axis (rad) that projects validly."""
        return self._theta_max

    # projection -----------------------------------------------------------------------------
    def _theta_d(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``theta_d`` and ``d theta_d / d theta``."""
        k1, k2, k3, k4 = self._D
        t2 = theta * theta
        poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
        dpoly = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))
        return theta * poly, dpoly

    def project(self, points_cam: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame points ``(N, 3)`` m -> ``uv (N, 2)`` px and ``valid (N,)``."""
        uv, valid, _, _ = self._project(as_points(points_cam, "points_cam", 3), False)
        return uv, valid

    def project_jacobians(
        self, points_cam: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Project with the analytic Jacobians.

        Returns
        -------
        uv, valid : ndarray
            As :meth:`project`.
        J_point : ndarray, shape (N, 2, 3)
            d uv / d point, px/m.
        J_intrinsics : ndarray, shape (N, 2, 8)
            d uv / d (fx, fy, cx, cy, k1, k2, k3, k4).
        """
        uv, valid, Jp, Ji = self._project(as_points(points_cam, "points_cam", 3), True)
        return uv, valid, Jp, Ji  # type: ignore[return-value]

    def _project(self, p: np.ndarray, jac: bool) -> tuple[Any, Any, Any, Any]:
        X, Y, Z = p[:, 0], p[:, 1], p[:, 2]
        rho = np.hypot(X, Y)
        theta = np.arctan2(rho, Z)
        td, dtd = self._theta_d(theta)
        axis = rho <= 1e-12 * np.maximum(np.abs(Z), 1e-300)  # on the optical axis
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(axis, 1.0 / Z, td / np.where(axis, 1.0, rho))
        xd, yd = scale * X, scale * Y
        fx, fy = self._K[0, 0], self._K[1, 1]
        uv = np.column_stack([fx * xd + self._K[0, 2], fy * yd + self._K[1, 2]])
        norm = np.linalg.norm(p, axis=1)
        with np.errstate(invalid="ignore"):
            valid = (norm > 0) & (theta < self._theta_max) & (~axis | (Z > 0)) & self.in_image(uv)
        if not jac:
            return uv, valid, None, None
        n = len(p)
        with np.errstate(divide="ignore", invalid="ignore"):
            R2 = rho * rho + Z * Z
            rs = np.where(axis, 1.0, rho)
            dth = np.stack([Z * X / (rs * R2), Z * Y / (rs * R2), -rho / R2], -1)  # (N, 3)
            ux, uy = X / rs, Y / rs  # azimuth direction
            Jn = np.empty((n, 2, 3))
            # xd = td * ux: d td = dtd * dtheta; d ux / d (X, Y) = (1 - ux², -ux uy) / rho
            Jn[:, 0, :] = dtd[:, None] * dth * ux[:, None]
            Jn[:, 1, :] = dtd[:, None] * dth * uy[:, None]
            Jn[:, 0, 0] += td * (1.0 - ux * ux) / rs
            Jn[:, 0, 1] += td * (-ux * uy) / rs
            Jn[:, 1, 0] += td * (-ux * uy) / rs
            Jn[:, 1, 1] += td * (1.0 - uy * uy) / rs
        if axis.any():  # the pinhole limit: xd = X / Z
            a = np.flatnonzero(axis)
            Jn[a] = 0.0
            Jn[a, 0, 0] = Jn[a, 1, 1] = 1.0 / Z[a]
            Jn[a, 0, 2], Jn[a, 1, 2] = -X[a] / Z[a] ** 2, -Y[a] / Z[a] ** 2
        Jp = Jn * np.array([fx, fy])[None, :, None]
        Ji = np.zeros((n, 2, 8))
        Ji[:, 0, 0], Ji[:, 1, 1] = xd, yd
        Ji[:, 0, 2] = Ji[:, 1, 3] = 1.0
        powers = theta[:, None] ** np.array([3, 5, 7, 9])[None, :]
        dirx = np.where(axis, 0.0, ux)
        diry = np.where(axis, 0.0, uy)
        Ji[:, 0, 4:] = fx * powers * dirx[:, None]
        Ji[:, 1, 4:] = fy * powers * diry[:, None]
        return uv, valid, Jp, Ji

    def bearing(self, uv: ArrayLike) -> np.ndarray:
        """Map pixels ``uv (N, 2)`` to unit rays ``(N, 3)`` in the optical frame.

        NaN where ``theta_d`` has no inverse below :attr:`theta_max`.
        """
        q = as_points(uv, "uv", 2)
        xd = (q[:, 0] - self._K[0, 2]) / self._K[0, 0]
        yd = (q[:, 1] - self._K[1, 2]) / self._K[1, 1]
        rd = np.hypot(xd, yd)
        td_max, _ = self._theta_d(np.array([self._theta_max]))
        theta = np.minimum(rd, self._theta_max)
        for _ in range(30):  # Newton on theta_d(theta) = rd (monotonic below theta_max)
            f, df = self._theta_d(theta)
            step = (f - rd) / df
            theta = np.clip(theta - step, 0.0, self._theta_max)
            if float(np.max(np.abs(step), initial=0.0)) < 1e-15:
                break
        f, _ = self._theta_d(theta)
        ok = (rd <= td_max[0]) & (np.abs(f - rd) < 1e-9)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(rd > 0, np.sin(theta) / np.where(rd > 0, rd, 1.0), 1.0)
        rays = np.column_stack([c * xd, c * yd, np.cos(theta)])
        rays[~ok] = np.nan
        return rays

    def unproject(self, uv: ArrayLike, depth: ArrayLike) -> np.ndarray:
        """Map pixels ``uv (N, 2)`` and depths ``z`` (m, scalar or ``(N,)``) to points ``(N, 3)``.

        The depth is along the optical axis; rays at or beyond 90° have no such depth (NaN).
        """
        rays = self.bearing(uv)
        d = as_array(depth, "depth")
        if d.ndim > 1 or (d.ndim == 1 and len(d) != len(rays)):
            raise InvalidInputError(
                f"depth: expected a scalar or shape ({len(rays)},), got {d.shape}"
            )
        d = np.broadcast_to(d, (len(rays),))
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(rays[:, 2] > 0, d / rays[:, 2], np.nan)
        return rays * s[:, None]

    # images ---------------------------------------------------------------------------------
    def undistort_image(self, image: np.ndarray, balance: float = 0.0) -> np.ndarray:
        """Render an image of this camera as a pinhole image (``cv2.fisheye`` remap).

        ``balance`` 0 keeps the focal length, 1 keeps every source pixel. Remap tables are cached.
        """
        import cv2

        from robopercept.core.validate import check_image

        check_image(image, "image")
        if (image.shape[1], image.shape[0]) != self._size:
            raise InvalidInputError(
                f"image: expected {self._size[0]}x{self._size[1]} px for this camera, got {image.shape[1]}x{image.shape[0]}"
            )
        cache = self.__dict__.setdefault("_remap", {})
        if balance not in cache:
            newK = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(
                self._K, self._D, self._size, np.eye(3), balance=float(balance)
            )
            cache[balance] = cv2.fisheye.initUndistortRectifyMap(
                self._K, self._D, np.eye(3), newK, self._size, cv2.CV_16SC2
            )
        m1, m2 = cache[balance]
        return cv2.remap(image, m1, m2, cv2.INTER_LINEAR)

    # persistence ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """ROS ``camera_info`` layout with ``distortion_model: equidistant``."""
        return self._ros_dict("equidistant", self._D)

    def allclose(self, other: FisheyeCamera, atol: float = 1e-9) -> bool:
        """True when size, ``K`` and ``D`` agree to ``atol``."""
        return self._size == other._size and bool(
            np.allclose(self._K, other._K, atol=atol) and np.allclose(self._D, other._D, atol=atol)
        )

    def __repr__(self) -> str:
        k1, k2, k3, k4 = self._D
        return (
            f"FisheyeCamera(fx={self.fx:.3f}, fy={self.fy:.3f}, cx={self.cx:.3f}, cy={self.cy:.3f}, "
            f"D=({k1:.4g}, {k2:.4g}, {k3:.4g}, {k4:.4g}), size={self._size})"
        )
