"""SO(3): 3-D rotations as value objects (stored as an orthonormal 3x3 matrix).

Tangent vectors are rotation vectors ``omega`` (axis * angle, rad). Quaternions are ``(x, y, z, w)``
(the TUM / ROS order) with ``w >= 0``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array
from robopercept.geometry._util import _EPS, hat3, points, vec

__all__ = ["SO3"]


class SO3:
    """A rotation. ``a @ b`` composes, ``a.act(p)`` rotates ``(N, 3)`` points."""

    __slots__ = ("_R",)
    __hash__ = None  # mutable-array backed; compare with ``allclose``

    def __init__(self, R: ArrayLike | None = None, *, check: bool = True) -> None:
        if R is None:
            self._R = np.eye(3)
            return
        R = as_array(R, "R", shape=(3, 3))
        if check:
            err = np.abs(R @ R.T - np.eye(3)).max()
            if err > 1e-6 or np.linalg.det(R) <= 0:
                raise InvalidInputError(
                    f"R: expected a rotation matrix (orthonormal, det +1), got |R R^T - I| = {err:.2e}, "
                    f"det = {np.linalg.det(R):.4f}; use SO3.from_matrix(R, orthonormalize=True)"
                )
        self._R = R.copy()

    # constructors ---------------------------------------------------------------------------
    @classmethod
    def identity(cls) -> SO3:
        return cls()

    @classmethod
    def from_matrix(cls, R: ArrayLike, orthonormalize: bool = False) -> SO3:
        """From a 3x3 matrix; with ``orthonormalize`` project to the nearest rotation (SVD)."""
        R = as_array(R, "R", shape=(3, 3))
        if orthonormalize:
            U, _, Vt = np.linalg.svd(R)
            R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        return cls(R)

    @classmethod
    def exp(cls, omega: ArrayLike) -> SO3:
        """Rotation from a rotation vector ``omega`` (rad), Rodrigues' formula."""
        w = vec(omega, "omega", 3)
        theta2 = float(w @ w)
        K = hat3(w)
        if theta2 < _EPS:
            a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
        else:
            theta = np.sqrt(theta2)
            a, b = np.sin(theta) / theta, (1.0 - np.cos(theta)) / theta2
        return cls(np.eye(3) + a * K + b * (K @ K), check=False)

    from_rotvec = exp

    @classmethod
    def from_quat(cls, q: ArrayLike) -> SO3:
        """From a quaternion ``(x, y, z, w)``; it is normalised, a zero quaternion is an error."""
        q = vec(q, "quaternion", 4)
        n = np.linalg.norm(q)
        if n < 1e-12:
            raise InvalidInputError(f"quaternion: expected non-zero norm, got {q.tolist()}")
        x, y, z, w = q / n
        return cls(
            np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
                ]
            ),
            check=False,
        )

    @classmethod
    def from_rpy(cls, roll: float, pitch: float, yaw: float) -> SO3:
        """From roll, pitch, yaw in rad (fixed axes x, y, z: ``R = Rz(yaw) Ry(pitch) Rx(roll)``)."""
        cr, sr, cp, sp, cy, sy = (
            np.cos(roll),
            np.sin(roll),
            np.cos(pitch),
            np.sin(pitch),
            np.cos(yaw),
            np.sin(yaw),
        )
        return cls(
            np.array(
                [
                    [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                    [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                    [-sp, cp * sr, cp * cr],
                ]
            ),
            check=False,
        )

    @classmethod
    def random(cls, rng: np.random.Generator) -> SO3:
        """Uniformly distributed rotation."""
        q = rng.normal(size=4)
        return cls.from_quat(q)

    # accessors ------------------------------------------------------------------------------
    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 rotation matrix (a copy)."""
        return self._R.copy()

    def as_quat(self) -> np.ndarray:
        """Quaternion ``(x, y, z, w)`` with ``w >= 0`` (Shepperd's method, stable everywhere)."""
        R = self._R
        tr = np.trace(R)
        diag = np.array([R[0, 0], R[1, 1], R[2, 2], tr])
        k = int(np.argmax(diag))
        if k == 3:
            s = 2.0 * np.sqrt(max(1.0 + tr, 0.0))
            q = np.array(
                [
                    (R[2, 1] - R[1, 2]) / s,
                    (R[0, 2] - R[2, 0]) / s,
                    (R[1, 0] - R[0, 1]) / s,
                    0.25 * s,
                ]
            )
        else:
            i, j, m = k, (k + 1) % 3, (k + 2) % 3
            s = 2.0 * np.sqrt(max(1.0 + R[i, i] - R[j, j] - R[m, m], 0.0))
            q = np.empty(4)
            q[i] = 0.25 * s
            q[j] = (R[j, i] + R[i, j]) / s
            q[m] = (R[m, i] + R[i, m]) / s
            q[3] = (R[m, j] - R[j, m]) / s
        q /= np.linalg.norm(q)
        return -q if q[3] < 0 else q

    def log(self) -> np.ndarray:
        """Rotation vector (rad) with angle in [0, pi]."""
        x, y, z, w = self.as_quat()
        v = np.array([x, y, z])
        n = np.linalg.norm(v)
        if n < 1e-10:
            return 2.0 * v / w  # first-order, exact to O(n^3)
        return 2.0 * np.arctan2(n, w) / n * v

    as_rotvec = log

    def as_rpy(self) -> np.ndarray:
        """Roll, pitch, yaw in rad, the inverse of :meth:`from_rpy` (pitch in [-pi/2, pi/2])."""
        R = self._R
        pitch = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
        if abs(R[2, 0]) < 1.0 - 1e-9:
            roll = np.arctan2(R[2, 1], R[2, 2])
            yaw = np.arctan2(R[1, 0], R[0, 0])
        else:  # gimbal lock: put everything in yaw
            roll = 0.0
            yaw = np.arctan2(-R[0, 1], R[1, 1])
        return np.array([roll, pitch, yaw])

    @property
    def angle(self) -> float:
        """Rotation angle in rad, in [0, pi]."""
        return float(np.linalg.norm(self.log()))

    # group operations -----------------------------------------------------------------------
    def __matmul__(self, other: SO3) -> SO3:
        if not isinstance(other, SO3):
            return NotImplemented
        return SO3(self._R @ other._R, check=False)

    def inverse(self) -> SO3:
        return SO3(self._R.T.copy(), check=False)

    def act(self, p: ArrayLike) -> np.ndarray:
        """Rotate points ``(N, 3)`` (or one ``(3,)``) -> same shape."""
        pts, single = points(p, "points", 3)
        out = pts @ self._R.T
        return out[0] if single else out

    def adjoint(self) -> np.ndarray:
        """Adjoint matrix (equals R for SO(3))."""
        return self._R.copy()

    def interpolate(self, other: SO3, t: float) -> SO3:
        """Geodesic (slerp) from ``self`` (t=0) to ``other`` (t=1)."""
        return self @ SO3.exp(float(t) * (self.inverse() @ other).log())

    def allclose(self, other: SO3, atol: float = 1e-9) -> bool:
        return bool(np.allclose(self._R, other._R, atol=atol, rtol=0.0))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SO3) and bool(np.array_equal(self._R, other._R))

    def __repr__(self) -> str:
        return f"SO3(rotvec={np.array2string(self.log(), precision=6)})"
