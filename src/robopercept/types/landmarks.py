"""``Landmarks``: a map of point landmarks with identities and optional covariances."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Self

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array
from robopercept.types._checks import covariance_stack
from robopercept.types._container import ItemContainer

__all__ = ["Landmarks"]


@dataclass(eq=False)
class Landmarks(ItemContainer):
    """L landmarks: ``ids (L,)`` int, positions ``xy (L, 2)`` **or** ``xyz (L, 3)`` in m, ``cov (L, D, D)``."""

    ids: np.ndarray
    xy: np.ndarray | None = None
    xyz: np.ndarray | None = None
    cov: np.ndarray | None = None
    data: dict[str, np.ndarray] = field(default_factory=dict)

    _items: ClassVar[tuple[str, ...]] = ("ids", "xy", "xyz", "cov")

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids)
        if ids.size and ids.dtype.kind not in "iu":
            raise InvalidInputError(f"Landmarks.ids: expected integers, got dtype {ids.dtype}")
        self.ids = as_array(ids.reshape(-1), "Landmarks.ids", dtype=np.int64)
        n = len(self.ids)
        if (self.xy is None) == (self.xyz is None):
            raise InvalidInputError("Landmarks: give exactly one of xy (L, 2) or xyz (L, 3)")
        if self.xy is not None:
            self.xy = as_array(
                np.asarray(self.xy, dtype=np.float64).reshape(-1, 2), "Landmarks.xy", shape=(n, 2)
            )
        else:
            self.xyz = as_array(
                np.asarray(self.xyz, dtype=np.float64).reshape(-1, 3), "Landmarks.xyz", shape=(n, 3)
            )
        if self.cov is not None:
            self.cov = covariance_stack(
                np.asarray(self.cov, dtype=np.float64).reshape(n, self.dim, self.dim),
                "Landmarks.cov",
                n,
                self.dim,
            )
        if len(np.unique(self.ids)) != n:
            vals, counts = np.unique(self.ids, return_counts=True)
            raise InvalidInputError(
                f"Landmarks.ids: ids must be unique, {int(vals[counts > 1][0])} appears more than once"
            )
        self.data = {k: np.asarray(v) for k, v in self.data.items()}
        self._check_lengths()

    @classmethod
    def empty(cls, dim: int = 2) -> Self:
        return (
            cls(np.zeros(0, dtype=np.int64), xy=np.zeros((0, 2)))
            if dim == 2
            else cls(np.zeros(0, dtype=np.int64), xyz=np.zeros((0, 3)))
        )

    @property
    def dim(self) -> int:
        return 2 if self.xy is not None else 3

    @property
    def pos(self) -> np.ndarray:
        """Positions ``(L, D)`` whichever of ``xy``/``xyz`` is set."""
        return self.xy if self.xy is not None else self.xyz  # type: ignore[return-value]

    def by_id(self, ids: np.ndarray) -> Self:
        """Landmarks in the order of ``ids``; raises naming the first unknown id."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        order = np.argsort(self.ids)
        pos = np.searchsorted(self.ids[order], ids)
        pos = np.clip(pos, 0, max(len(self) - 1, 0))
        found = (
            (len(self) > 0) & (self.ids[order][pos] == ids)
            if len(self)
            else np.zeros(len(ids), bool)
        )
        if not np.all(found):
            raise InvalidInputError(f"Landmarks.by_id: unknown landmark id {int(ids[~found][0])}")
        return self[order[pos]]
