"""``PoseWithCovariance``: a pose with a Gaussian in its tangent space."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE2, SE3
from robopercept.types._checks import covariance

__all__ = ["PoseWithCovariance"]


@dataclass(frozen=True, eq=False)
class PoseWithCovariance:
    """Pose and covariance of a **right** perturbation: ``T = pose @ exp(xi)``, ``xi ~ N(0, cov)``.

    ``cov`` is ``(3, 3)`` over ``(x, y, theta)`` for SE2, ``(6, 6)`` over ``(x, y, z, rx, ry, rz)``
    for SE3 (the ROS order), in the body frame of ``pose``. Use :meth:`to_left` for a covariance of
    the left perturbation ``T = exp(xi) @ pose`` (world frame).
    """

    pose: SE2 | SE3
    cov: np.ndarray
    stamp: float = 0.0
    frame_id: str = "world"

    def __post_init__(self) -> None:
        if not isinstance(self.pose, (SE2, SE3)):
            raise InvalidInputError(
                f"PoseWithCovariance.pose: expected SE2 or SE3, got {type(self.pose).__name__}"
            )
        object.__setattr__(self, "cov", covariance(self.cov, "PoseWithCovariance.cov", self.dim))

    @property
    def dim(self) -> int:
        return 3 if isinstance(self.pose, SE2) else 6

    def to_left(self) -> np.ndarray:
        """Covariance of the equivalent left (world-frame) perturbation: ``Ad cov Ad^T``."""
        A = self.pose.adjoint()
        return A @ self.cov @ A.T

    @classmethod
    def from_left(cls, pose: SE2 | SE3, cov_left: np.ndarray, **kw: object) -> PoseWithCovariance:
        """Build from a world-frame (left) covariance."""
        Ainv = np.linalg.inv(pose.adjoint())
        return cls(pose, Ainv @ np.asarray(cov_left, dtype=np.float64) @ Ainv.T, **kw)  # type: ignore[arg-type]

    def sample(self, n: int, rng: np.random.Generator) -> list[SE2 | SE3]:
        """Draw ``n`` poses from the distribution."""
        xi = rng.multivariate_normal(np.zeros(self.dim), self.cov, size=n, method="eigh")
        cls = type(self.pose)
        return [self.pose @ cls.exp(x) for x in xi]
