"""Input validation helpers used once at public entry points.

Each helper returns the converted array so callers can write ``x = as_points(x, "uv", 2)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robopercept.core.errors import InvalidInputError, ShapeError

__all__ = [
    "as_array",
    "as_points",
    "check_finite",
    "check_image",
    "check_positive",
    "check_shape",
    "check_square_matrix",
]


def _fmt_shape(shape: Sequence[int | None]) -> str:
    return (
        "("
        + ", ".join("*" if s is None else str(s) for s in shape)
        + ("," if len(shape) == 1 else "")
        + ")"
    )


def check_shape(a: np.ndarray, name: str, shape: Sequence[int | None]) -> None:
    """Raise :class:`ShapeError` unless ``a.shape`` matches ``shape`` (``None`` = any length)."""
    if a.ndim != len(shape) or any(
        s is not None and s != d for s, d in zip(shape, a.shape, strict=True)
    ):
        raise ShapeError(f"{name}: expected shape {_fmt_shape(shape)}, got {a.shape}")


def check_finite(a: np.ndarray, name: str) -> None:
    """Raise :class:`InvalidInputError` naming the first non-finite element of ``a``."""
    if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        idx = tuple(int(i) for i in bad)
        v = complex(a[idx]) if a.dtype.kind == "c" else float(a[idx])
        where = f" at index {idx if len(idx) > 1 else idx[0]}" if idx else ""
        shown = (
            "NaN"
            if v != v
            else ("Inf" if v == float("inf") else "-Inf" if v == -float("inf") else repr(v))
        )
        raise InvalidInputError(f"{name}: expected finite values, got {shown}{where}")


def as_array(
    x: object,
    name: str,
    shape: Sequence[int | None] | None = None,
    dtype: type | np.dtype = np.float64,
    finite: bool = True,
) -> np.ndarray:
    """Convert ``x`` to an ndarray of ``dtype`` and check its shape and finiteness."""
    if x is None:  # numpy would make it a 0-d NaN
        raise InvalidInputError(f"{name}: expected an array, got None")
    kind = getattr(x, "dtype", None)
    if kind is not None and np.dtype(kind).kind == "c" and np.dtype(dtype).kind != "c":
        raise InvalidInputError(f"{name}: expected real values, got a complex array")
    try:
        a = np.asarray(x, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name}: cannot convert {type(x).__name__} to {np.dtype(dtype)} array ({exc})"
        ) from None
    if shape is not None:
        check_shape(a, name, shape)
    if finite:
        check_finite(a, name)
    return a


def as_points(x: object, name: str, dim: int, finite: bool = True) -> np.ndarray:
    """Return ``x`` as a float64 ``(N, dim)`` array; a single ``(dim,)`` point becomes ``(1, dim)``."""
    a = as_array(x, name, dtype=np.float64, finite=finite)
    if a.ndim == 1 and a.shape[0] == dim:
        a = a[None, :]
    if a.ndim == 1 and a.size == 0:
        a = a.reshape(0, dim)
    check_shape(a, name, (None, dim))
    return a


def check_square_matrix(x: object, name: str, n: int) -> np.ndarray:
    """Return ``x`` as a finite float64 ``(n, n)`` array."""
    return as_array(x, name, shape=(n, n))


def check_positive(value: float, name: str, strict: bool = True) -> float:
    """Return ``value`` as float, raising unless it is finite and (strictly) positive."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(v) or (v <= 0 if strict else v < 0):
        raise InvalidInputError(
            f"{name}: expected a {'positive' if strict else 'non-negative'} number, got {value!r}"
        )
    return v


def check_image(image: object, name: str = "image", min_size: int = 1) -> np.ndarray:
    """Check an ``(H, W)`` or ``(H, W, 3)`` uint8 image and return it unchanged."""
    if not isinstance(image, np.ndarray):
        raise InvalidInputError(f"{name}: expected a numpy uint8 image, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InvalidInputError(f"{name}: expected dtype uint8, got {image.dtype}")
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ShapeError(f"{name}: expected shape (H, W) or (H, W, 3), got {image.shape}")
    if min(image.shape[:2]) < min_size:
        raise InvalidInputError(
            f"{name}: image is {image.shape[1]}x{image.shape[0]} px, smaller than {min_size} px"
        )
    return image
