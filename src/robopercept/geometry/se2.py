"""SE(2): planar rigid transforms ``(x, y, theta)`` as value objects.

Tangent vectors are ``xi = (rho_x, rho_y, theta)``; ``exp``/``log`` are the exact group maps (so a
constant-twist motion is a circular arc). Angles are rad, wrapped to (-pi, pi].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from robopercept.core.validate import as_array
from robopercept.geometry._util import points, vec
from robopercept.geometry.angles import wrap_angle

__all__ = ["SE2"]


def _v_coeffs(theta: float) -> tuple[float, float]:
    """Return ``(sin t / t, (1 - cos t) / t)`` with Taylor series near zero."""
    if abs(theta) < 1e-4:
        t2 = theta * theta
        return 1.0 - t2 / 6.0, theta / 2.0 - theta * t2 / 24.0
    return np.sin(theta) / theta, (1.0 - np.cos(theta)) / theta


class SE2:
    """Planar pose ``world_T_body``: ``a @ b`` composes, ``a.act(p)`` maps ``(N, 2)`` points."""

    __slots__ = ("_theta", "_xy")
    __hash__ = None

    def __init__(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> None:
        xyt = as_array([x, y, theta], "SE2(x, y, theta)", shape=(3,))
        self._xy = xyt[:2].copy()
        self._theta = float(wrap_angle(xyt[2]))

    @classmethod
    def _trusted(cls, x: float, y: float, theta: float) -> SE2:
        """Construct from values already known to be finite (group operations): no validation."""
        out = cls.__new__(cls)
        out._xy = np.array([x, y], dtype=np.float64)
        out._theta = float(np.pi - (np.pi - theta) % (2.0 * np.pi))
        return out

    @classmethod
    def identity(cls) -> SE2:
        return cls()

    @classmethod
    def from_xytheta(cls, xyt: ArrayLike) -> SE2:
        x, y, t = vec(xyt, "xytheta", 3)
        return cls(x, y, t)

    @classmethod
    def from_matrix(cls, T: ArrayLike) -> SE2:
        """From a 3x3 homogeneous matrix (the rotation part is read via atan2)."""
        T = as_array(T, "T", shape=(3, 3))
        return cls(T[0, 2], T[1, 2], np.arctan2(T[1, 0], T[0, 0]))

    @classmethod
    def exp(cls, xi: ArrayLike) -> SE2:
        """Exponential map of ``xi = (rho_x, rho_y, theta)``."""
        rx, ry, t = vec(xi, "xi", 3)
        a, b = _v_coeffs(t)
        return cls(a * rx - b * ry, b * rx + a * ry, t)

    # accessors ------------------------------------------------------------------------------
    @property
    def x(self) -> float:
        return float(self._xy[0])

    @property
    def y(self) -> float:
        return float(self._xy[1])

    @property
    def theta(self) -> float:
        return self._theta

    @property
    def translation(self) -> np.ndarray:
        return self._xy.copy()

    @property
    def rotation(self) -> np.ndarray:
        """2x2 rotation matrix."""
        c, s = np.cos(self._theta), np.sin(self._theta)
        return np.array([[c, -s], [s, c]])

    def as_xytheta(self) -> np.ndarray:
        return np.array([self._xy[0], self._xy[1], self._theta])

    def as_matrix(self) -> np.ndarray:
        T = np.eye(3)
        T[:2, :2] = self.rotation
        T[:2, 2] = self._xy
        return T

    def log(self) -> np.ndarray:
        """Tangent vector ``(rho_x, rho_y, theta)`` with theta in (-pi, pi]."""
        t = self._theta
        a, b = _v_coeffs(t)
        det = a * a + b * b
        x, y = self._xy
        return np.array([(a * x + b * y) / det, (-b * x + a * y) / det, t])

    # group operations -----------------------------------------------------------------------
    def __matmul__(self, other: SE2) -> SE2:
        if not isinstance(other, SE2):
            return NotImplemented
        c, s = np.cos(self._theta), np.sin(self._theta)
        ox, oy = other._xy
        return SE2._trusted(
            self._xy[0] + c * ox - s * oy, self._xy[1] + s * ox + c * oy, self._theta + other._theta
        )

    def inverse(self) -> SE2:
        c, s = np.cos(self._theta), np.sin(self._theta)
        x, y = self._xy
        return SE2._trusted(-c * x - s * y, s * x - c * y, -self._theta)

    def act(self, p: ArrayLike) -> np.ndarray:
        """Map points ``(N, 2)`` (or one ``(2,)``) from the body frame to the parent frame."""
        pts, single = points(p, "points", 2)
        out = pts @ self.rotation.T + self._xy
        return out[0] if single else out

    def adjoint(self) -> np.ndarray:
        """3x3 adjoint: ``T @ exp(xi) == exp(Ad @ xi) @ T``."""
        A = np.eye(3)
        A[:2, :2] = self.rotation
        A[0, 2] = self._xy[1]
        A[1, 2] = -self._xy[0]
        return A

    def interpolate(self, other: SE2, t: float) -> SE2:
        """Point at fraction ``t`` of the geodesic from ``self`` to ``other``."""
        return self @ SE2.exp(float(t) * (self.inverse() @ other).log())

    def allclose(self, other: SE2, atol: float = 1e-9) -> bool:
        dt = abs(wrap_angle(self._theta - other._theta))
        return bool(np.allclose(self._xy, other._xy, atol=atol, rtol=0.0) and dt <= atol)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SE2) and bool(
            np.array_equal(self.as_xytheta(), other.as_xytheta())
        )

    def __repr__(self) -> str:
        return f"SE2(x={self.x:.6g}, y={self.y:.6g}, theta={self._theta:.6g})"
