"""SE(3): 3-D rigid transforms (rotation + translation) as value objects.

Tangent vectors are ``xi = (rho, phi)``: translation part first, then the rotation vector (the ROS
``PoseWithCovariance`` order x, y, z, rx, ry, rz).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from robopercept.core.validate import as_array
from robopercept.geometry._util import hat3, points, vec
from robopercept.geometry.so3 import SO3

__all__ = ["SE3"]


def _left_jacobian(phi: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobian ``V(phi)`` used by the SE(3) exponential."""
    theta2 = float(phi @ phi)
    K = hat3(phi)
    if theta2 < 1e-8:
        b, c = 0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0
    else:
        theta = np.sqrt(theta2)
        b = (1.0 - np.cos(theta)) / theta2
        c = (theta - np.sin(theta)) / (theta2 * theta)
    return np.eye(3) + b * K + c * (K @ K)


def _left_jacobian_inv(phi: np.ndarray) -> np.ndarray:
    theta2 = float(phi @ phi)
    K = hat3(phi)
    if theta2 < 1e-8:
        c = 1.0 / 12.0 + theta2 / 720.0
    else:
        theta = np.sqrt(theta2)
        # (1 - theta sin / (2 (1 - cos))) / theta^2: finite at theta = pi, unlike the cot form
        c = (1.0 - theta * np.sin(theta) / (2.0 * (1.0 - np.cos(theta)))) / theta2
    return np.eye(3) - 0.5 * K + c * (K @ K)


class SE3:
    """Rigid transform ``parent_T_child``: ``a @ b`` composes, ``a.act(p)`` maps ``(N, 3)`` points."""

    __slots__ = ("_rot", "_t")
    __hash__ = None

    def __init__(
        self, rotation: SO3 | None = None, translation: ArrayLike = (0.0, 0.0, 0.0)
    ) -> None:
        self._rot = SO3() if rotation is None else rotation
        self._t = vec(translation, "translation", 3).copy()

    @classmethod
    def _trusted(cls, rotation: SO3, translation: np.ndarray) -> SE3:
        """Construct from a rotation and a finite ``(3,)`` array (group operations): no validation."""
        out = cls.__new__(cls)
        out._rot = rotation
        out._t = translation
        return out

    @classmethod
    def identity(cls) -> SE3:
        return cls()

    @classmethod
    def from_matrix(cls, T: ArrayLike, orthonormalize: bool = False) -> SE3:
        T = as_array(T, "T", shape=(4, 4))
        return cls(SO3.from_matrix(T[:3, :3], orthonormalize=orthonormalize), T[:3, 3])

    @classmethod
    def from_rt(cls, rvec: ArrayLike, tvec: ArrayLike) -> SE3:
        """From an OpenCV ``(rvec, tvec)`` pair (e.g. ``camera_T_board`` from ``solvePnP``)."""
        return cls(
            SO3.exp(np.ravel(np.asarray(rvec, dtype=np.float64))),
            np.ravel(np.asarray(tvec, dtype=np.float64)),
        )

    @classmethod
    def from_tum(cls, xyz_qxyzw: ArrayLike) -> SE3:
        """From the 7 TUM numbers ``x y z qx qy qz qw``."""
        v = vec(xyz_qxyzw, "pose (x y z qx qy qz qw)", 7)
        return cls(SO3.from_quat(v[3:]), v[:3])

    @classmethod
    def exp(cls, xi: ArrayLike) -> SE3:
        """Exponential map of ``xi = (rho (3,), phi (3,))``."""
        xi = vec(xi, "xi", 6)
        phi = xi[3:]
        return cls(SO3.exp(phi), _left_jacobian(phi) @ xi[:3])

    @classmethod
    def random(cls, rng: np.random.Generator, scale: float = 1.0) -> SE3:
        return cls(SO3.random(rng), rng.normal(scale=scale, size=3))

    # accessors ------------------------------------------------------------------------------
    @property
    def rotation(self) -> SO3:
        return self._rot

    @property
    def translation(self) -> np.ndarray:
        return self._t.copy()

    def as_matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self._rot.matrix
        T[:3, 3] = self._t
        return T

    def as_rt(self) -> tuple[np.ndarray, np.ndarray]:
        """OpenCV ``(rvec (3,), tvec (3,))``."""
        return self._rot.log(), self._t.copy()

    def as_tum(self) -> np.ndarray:
        """``x y z qx qy qz qw``."""
        return np.concatenate([self._t, self._rot.as_quat()])

    def log(self) -> np.ndarray:
        phi = self._rot.log()
        return np.concatenate([_left_jacobian_inv(phi) @ self._t, phi])

    # group operations -----------------------------------------------------------------------
    def __matmul__(self, other: SE3) -> SE3:
        if not isinstance(other, SE3):
            return NotImplemented
        R = self._rot._R
        return SE3._trusted(self._rot @ other._rot, self._t + R @ other._t)

    def inverse(self) -> SE3:
        rinv = self._rot.inverse()
        return SE3._trusted(rinv, -(rinv._R @ self._t))

    def act(self, p: ArrayLike) -> np.ndarray:
        """Map points ``(N, 3)`` (or one ``(3,)``) from the child to the parent frame."""
        pts, single = points(p, "points", 3)
        out = pts @ self._rot.matrix.T + self._t
        return out[0] if single else out

    def adjoint(self) -> np.ndarray:
        """6x6 adjoint for ``(rho, phi)`` ordering: ``T @ exp(xi) == exp(Ad @ xi) @ T``."""
        R = self._rot.matrix
        A = np.zeros((6, 6))
        A[:3, :3] = R
        A[3:, 3:] = R
        A[:3, 3:] = hat3(self._t) @ R
        return A

    def interpolate(self, other: SE3, t: float) -> SE3:
        """Point at fraction ``t`` of the SE(3) geodesic (screw motion) from ``self`` to ``other``."""
        return self @ SE3.exp(float(t) * (self.inverse() @ other).log())

    def allclose(self, other: SE3, atol: float = 1e-9) -> bool:
        return self._rot.allclose(other._rot, atol) and bool(
            np.allclose(self._t, other._t, atol=atol, rtol=0.0)
        )

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, SE3)
            and self._rot == other._rot
            and bool(np.array_equal(self._t, other._t))
        )

    def __repr__(self) -> str:
        return f"SE3(t={np.array2string(self._t, precision=6)}, rotvec={np.array2string(self._rot.log(), precision=6)})"
