"""Range sensors with ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array
from robopercept.sim.raycast import cast_rays
from robopercept.types import RangeScan

__all__ = ["LaserScanner"]


@dataclass(frozen=True)
class LaserScanner:
    """Planar laser: ``beams`` over ``fov`` rad centred on the robot's x axis, ``max_range`` m,
    Gaussian range noise ``sigma`` m and per-beam ``dropout`` probability (NaN range)."""

    beams: int = 360
    fov: float = 2 * np.pi
    max_range: float = 10.0
    sigma: float = 0.0
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if int(self.beams) < 1:
            raise InvalidInputError(f"LaserScanner.beams: expected >= 1, got {self.beams}")
        if not 0 < self.fov <= 2 * np.pi:
            raise InvalidInputError(
                f"LaserScanner.fov: expected 0 < fov <= 2 pi rad, got {self.fov}"
            )
        if not self.max_range > 0:
            raise InvalidInputError(f"LaserScanner.max_range: expected > 0 m, got {self.max_range}")
        if self.sigma < 0 or not 0 <= self.dropout < 1:
            raise InvalidInputError(
                f"LaserScanner: expected sigma >= 0 and 0 <= dropout < 1, got {self.sigma}, {self.dropout}"
            )

    @property
    def bearings(self) -> np.ndarray:
        """Beam bearings ``(beams,)`` rad in the sensor frame (a full circle has no duplicate beam)."""
        n = int(self.beams)
        if np.isclose(self.fov, 2 * np.pi):
            return -np.pi + (np.arange(n) + 0.5) * (2 * np.pi / n)
        return np.linspace(-self.fov / 2, self.fov / 2, n)

    def scan(
        self,
        pose: np.ndarray,
        segments: np.ndarray,
        rng: np.random.Generator | None = None,
        stamp: float = 0.0,
    ) -> tuple[RangeScan, np.ndarray]:
        """Measured scan from robot ``pose (3,)`` and the true ranges ``(beams,)`` (NaN = no hit)."""
        p = as_array(pose, "pose", shape=(3,))
        b = self.bearings
        true, _ = cast_rays(p[:2], p[2] + b, segments, self.max_range)
        meas = true.copy()
        if rng is not None:
            if self.sigma > 0:
                meas = meas + rng.normal(0.0, self.sigma, len(b))
            if self.dropout > 0:
                meas[rng.random(len(b)) < self.dropout] = np.nan
        meas = np.where(meas < 0, 0.0, meas)
        var = np.full(len(b), self.sigma**2)
        return RangeScan(b, meas, var, stamp=stamp, max_range=self.max_range), true
