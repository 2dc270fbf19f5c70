"""``RangeScan``: ranges over bearings, with per-beam variance."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Self

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array
from robopercept.geometry.angles import wrap_angle
from robopercept.types._container import ItemContainer

__all__ = ["RangeScan"]


@dataclass(eq=False)
class RangeScan(ItemContainer):
    """M beams: ``bearing (M,)`` rad in the sensor frame, ``range (M,)`` m, ``range_var (M,)`` m².

    A beam without a return has ``range = NaN`` (see :attr:`valid`); ranges must be >= 0 otherwise.
    ``range_var`` is None when the sensor gives no uncertainty.
    """

    bearing: np.ndarray
    range: np.ndarray
    range_var: np.ndarray | None = None
    stamp: float = 0.0
    frame_id: str = "laser"
    max_range: float = np.inf
    data: dict[str, np.ndarray] = field(default_factory=dict)

    _items: ClassVar[tuple[str, ...]] = ("bearing", "range", "range_var")

    def __post_init__(self) -> None:
        self.bearing = np.asarray(
            wrap_angle(as_array(np.ravel(self.bearing), "RangeScan.bearing")), dtype=np.float64
        ).reshape(-1)
        m = len(self.bearing)
        r = as_array(np.ravel(self.range), "RangeScan.range", shape=(m,), finite=False)
        if np.any(np.isinf(r)) or np.any(r[~np.isnan(r)] < 0):
            i = int(np.flatnonzero(np.isinf(r) | (np.nan_to_num(r, nan=0.0) < 0))[0])
            raise InvalidInputError(
                f"RangeScan.range: expected >= 0 m or NaN (no return), got {r[i]} at beam {i}"
            )
        self.range = r
        if self.range_var is not None:
            v = as_array(np.ravel(self.range_var), "RangeScan.range_var", shape=(m,), finite=False)
            if np.any(v[~np.isnan(v)] < 0):
                raise InvalidInputError("RangeScan.range_var: variances must be >= 0 m²")
            self.range_var = v
        self.data = {k: np.asarray(v) for k, v in self.data.items()}
        self._check_lengths()

    @classmethod
    def empty(cls) -> Self:
        return cls(np.zeros(0), np.zeros(0))

    @property
    def valid(self) -> np.ndarray:
        """Beams with a return ``(M,)`` bool."""
        return ~np.isnan(self.range)

    def points(self) -> np.ndarray:
        """End points of the valid beams ``(K, 2)`` in m, sensor frame."""
        v = self.valid
        return np.stack(
            [self.range[v] * np.cos(self.bearing[v]), self.range[v] * np.sin(self.bearing[v])],
            axis=1,
        )
