"""Struct-of-arrays base: boolean-mask / index selection, ``len``, ``empty()`` and ``concat()``.

A subclass is a dataclass that lists its per-item array fields in ``_items`` (first axis = item)
and may hold per-item extra columns in ``data``. Fields not listed are shared metadata and must
agree when concatenating.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, ClassVar, Self

import numpy as np

from robopercept.core.errors import InvalidInputError, ShapeError

__all__ = ["ItemContainer"]


class ItemContainer:
    """Mixin for dataclasses whose fields in ``_items`` share the first (item) axis."""

    _items: ClassVar[tuple[str, ...]] = ()
    _lists: ClassVar[tuple[str, ...]] = ()  # per-item Python lists (e.g. polygons)

    def __len__(self) -> int:
        return len(getattr(self, self._items[0]))

    def _check_lengths(self) -> None:
        n = len(self)
        for name in (*self._items, *self._lists):
            v = getattr(self, name)
            if v is not None and len(v) != n:
                raise ShapeError(
                    f"{type(self).__name__}.{name}: expected {n} items (like {self._items[0]}), got {len(v)}"
                )
        for key, col in getattr(self, "data", {}).items():
            if len(col) != n:
                raise ShapeError(
                    f"{type(self).__name__}.data[{key!r}]: expected {n} items, got {len(col)}"
                )

    def __getitem__(self, index: Any) -> Self:
        """Select items by boolean mask, integer indices or slice (always returns a container)."""
        if isinstance(index, (int, np.integer)):
            index = [int(index)]
        if isinstance(index, slice):
            idx = np.arange(len(self))[index]
        else:
            idx = np.asarray(index)
            if idx.dtype == bool:
                if idx.shape != (len(self),):
                    raise ShapeError(f"mask: expected shape ({len(self)},), got {idx.shape}")
                idx = np.flatnonzero(idx)
            elif idx.size == 0:
                idx = idx.astype(np.intp)
            elif idx.dtype.kind not in "iu":
                raise InvalidInputError(
                    f"index: expected a boolean mask, integers or a slice, got dtype {idx.dtype}"
                )
        changes: dict[str, Any] = {}
        for name in self._items:
            v = getattr(self, name)
            changes[name] = None if v is None else v[idx]
        for name in self._lists:
            v = getattr(self, name)
            changes[name] = None if v is None else [v[i] for i in idx]
        if hasattr(self, "data"):
            changes["data"] = {k: np.asarray(c)[idx] for k, c in self.data.items()}
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    @classmethod
    def concat(cls, parts: Sequence[Self]) -> Self:
        """Concatenate containers of this type; extra ``data`` keys must match in every part."""
        parts = list(parts)
        if not parts:
            return cls.empty()
        first = parts[0]
        changes: dict[str, Any] = {}
        for name in cls._items:
            vals = [getattr(p, name) for p in parts]
            if all(v is None for v in vals):
                changes[name] = None
            elif any(v is None for v in vals):
                raise InvalidInputError(
                    f"concat: field {name!r} is set in some parts and None in others"
                )
            else:
                changes[name] = np.concatenate(vals, axis=0)
        for name in cls._lists:
            vals = [getattr(p, name) for p in parts]
            if all(v is None for v in vals):
                changes[name] = None
            else:
                changes[name] = [
                    x
                    for p, v in zip(parts, vals, strict=True)
                    for x in (v if v is not None else [None] * len(p))
                ]
        if hasattr(first, "data"):
            keys = set(first.data)
            for p in parts[1:]:
                if set(p.data) != keys:
                    raise InvalidInputError(
                        f"concat: data keys differ: {sorted(keys)} vs {sorted(p.data)}"
                    )
            changes["data"] = {
                k: np.concatenate([np.asarray(p.data[k]) for p in parts], axis=0)
                for k in first.data
            }
        return dataclasses.replace(first, **changes)  # type: ignore[type-var]

    @classmethod
    def empty(cls) -> Self:  # pragma: no cover - overridden
        raise NotImplementedError
