"""``Trajectory``: time-stamped poses (SE2 as ``x y theta`` or SE3 as TUM ``x y z qx qy qz qw``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Self

import numpy as np

from robopercept.core.errors import InvalidInputError, ShapeError
from robopercept.core.validate import as_array
from robopercept.geometry import SE2, SE3
from robopercept.geometry.angles import wrap_angle
from robopercept.types._checks import covariance_stack
from robopercept.types._container import ItemContainer

__all__ = ["Trajectory"]


@dataclass(eq=False)
class Trajectory(ItemContainer):
    """T poses: ``stamp (T,)`` s (non-decreasing), ``poses (T, 3)`` or ``(T, 7)``, ``cov (T, D, D)``."""

    stamp: np.ndarray
    poses: np.ndarray
    cov: np.ndarray | None = None
    frame_id: str = "world"

    _items: ClassVar[tuple[str, ...]] = ("stamp", "poses", "cov")

    def __post_init__(self) -> None:
        self.stamp = as_array(np.ravel(self.stamp), "Trajectory.stamp")
        n = len(self.stamp)
        p = np.asarray(self.poses, dtype=np.float64)
        if p.size == 0:
            p = p.reshape(0, p.shape[-1] if p.ndim == 2 else 3)
        if p.ndim != 2 or p.shape[1] not in (3, 7) or len(p) != n:
            raise ShapeError(
                f"Trajectory.poses: expected shape ({n}, 3) or ({n}, 7), got {p.shape}"
            )
        p = as_array(p, "Trajectory.poses")
        if p.shape[1] == 3:
            p = p.copy()
            p[:, 2] = wrap_angle(p[:, 2])
        else:
            qn = np.linalg.norm(p[:, 3:], axis=1)
            if np.any(qn < 1e-9):
                raise InvalidInputError(
                    f"Trajectory.poses: zero quaternion at row {int(np.argmin(qn))}"
                )
            p = p.copy()
            p[:, 3:] /= qn[:, None]
        self.poses = p
        back = np.flatnonzero(np.diff(self.stamp) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise InvalidInputError(
                f"Trajectory.stamp: expected non-decreasing times, stamp[{i}] = {self.stamp[i]} < stamp[{i - 1}] = {self.stamp[i - 1]}"
            )
        if self.cov is not None:
            d = self.dof
            self.cov = covariance_stack(self.cov, "Trajectory.cov", n, d)
        self._check_lengths()

    @classmethod
    def empty(cls, dim: int = 3) -> Self:
        return cls(np.zeros(0), np.zeros((0, dim)))

    @property
    def is_se2(self) -> bool:
        return self.poses.shape[1] == 3

    @property
    def dof(self) -> int:
        return 3 if self.is_se2 else 6

    @property
    def xy(self) -> np.ndarray:
        """Positions in the plane ``(T, 2)``."""
        return self.poses[:, :2]

    def pose(self, i: int) -> SE2 | SE3:
        """Pose ``i`` as a group element."""
        row = self.poses[i]
        return SE2(*row) if self.is_se2 else SE3.from_tum(row)

    @classmethod
    def from_poses(cls, stamp: np.ndarray, poses: list[SE2] | list[SE3], **kw: object) -> Self:
        """Build from a list of SE2 or SE3 objects."""
        if poses and isinstance(poses[0], SE2):
            arr = np.array([p.as_xytheta() for p in poses])
        else:
            arr = np.array([p.as_tum() for p in poses]).reshape(-1, 7)
        return cls(np.asarray(stamp, dtype=np.float64), arr, **kw)  # type: ignore[arg-type]

    def interpolate(self, t: np.ndarray) -> Self:
        """Poses at times ``t (K,)`` within the stamp range (SE(2)/SE(3) geodesic between samples)."""
        t = as_array(np.ravel(t), "t")
        if len(self) == 0:
            raise InvalidInputError("Trajectory.interpolate: the trajectory is empty")
        if np.any(t < self.stamp[0]) or np.any(t > self.stamp[-1]):
            raise InvalidInputError(
                f"t: expected times within [{self.stamp[0]}, {self.stamp[-1]}] s, got [{t.min()}, {t.max()}]"
            )
        if len(self) == 1:
            return type(self)(t, np.repeat(self.poses, len(t), axis=0), frame_id=self.frame_id)
        j = np.clip(np.searchsorted(self.stamp, t, side="right"), 1, len(self) - 1)
        if self.is_se2:
            t0, t1 = self.stamp[j - 1], self.stamp[j]
            span = t1 - t0
            f = np.where(span > 0, (t - t0) / np.where(span > 0, span, 1.0), 0.0)
            poses = _se2_geodesic(self.poses[j - 1], self.poses[j], f)
            return type(self)(t, poses, frame_id=self.frame_id)
        out = []
        for tk, jk in zip(t, j, strict=True):
            if len(self) == 1:
                out.append(self.pose(0))
                continue
            t0, t1 = self.stamp[jk - 1], self.stamp[jk]
            f = 0.0 if t1 == t0 else (tk - t0) / (t1 - t0)
            out.append(self.pose(jk - 1).interpolate(self.pose(jk), f))
        return type(self).from_poses(t, out, frame_id=self.frame_id)


def _se2_geodesic(a: np.ndarray, b: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Row-wise ``a exp(f log(a^-1 b))`` for ``(K, 3)`` poses (vectorised SE(2) geodesic)."""
    ca, sa = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    rx, ry = ca * dx + sa * dy, -sa * dx + ca * dy
    phi = wrap_angle(b[:, 2] - a[:, 2])
    # log: V(phi)^-1 (rx, ry); exp: V(f phi) (f rho)
    small = np.abs(phi) < 1e-9
    ph = np.where(small, 1.0, phi)
    A = np.where(small, 1.0, np.sin(ph) / ph)
    B = np.where(small, 0.0, (1.0 - np.cos(ph)) / ph)
    det = A * A + B * B
    ux, uy = (A * rx + B * ry) / det, (-B * rx + A * ry) / det
    fp = f * phi
    smallf = np.abs(fp) < 1e-9
    fq = np.where(smallf, 1.0, fp)
    A2 = np.where(smallf, 1.0, np.sin(fq) / fq)
    B2 = np.where(smallf, 0.0, (1.0 - np.cos(fq)) / fq)
    px, py = f * (A2 * ux - B2 * uy), f * (B2 * ux + A2 * uy)
    return np.column_stack([a[:, 0] + ca * px - sa * py, a[:, 1] + sa * px + ca * py, a[:, 2] + fp])
