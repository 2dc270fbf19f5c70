"""What the pinhole-family camera models share.

``K`` without skew, the image size, the in-image test and the ROS ``camera_info`` layout.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array

__all__ = ["KCamera", "check_K", "check_principal_point", "check_size"]


def check_size(size: object) -> tuple[int, int]:
    """``(width, height)`` as positive ints, else InvalidInputError."""
    try:
        vals = [float(v) for v in size]  # type: ignore[union-attr]
        w, h = (int(v) for v in vals)
    except (TypeError, ValueError, OverflowError):
        raise InvalidInputError(f"size: expected (width, height) in px, got {size!r}") from None
    if vals != [w, h]:  # reliability D17: 640.5 was truncated to 640
        raise InvalidInputError(f"size: expected whole pixels (width, height), got {size!r}")
    if w <= 0 or h <= 0:
        raise InvalidInputError(f"size: expected positive (width, height), got {size!r}")
    return w, h


def check_K(K: ArrayLike) -> np.ndarray:
    """A ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` matrix with positive focal lengths."""
    K = as_array(K, "K", shape=(3, 3))
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InvalidInputError(
            f"K: expected positive focal lengths fx, fy, got fx={K[0, 0]}, fy={K[1, 1]}"
        )
    if abs(K[0, 1]) > 1e-12 or abs(K[1, 0]) > 1e-12 or np.any(np.abs(K[2] - [0, 0, 1]) > 1e-12):
        raise InvalidInputError(
            f"K: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {K.tolist()}"
        )
    return K.copy()


def check_principal_point(K: np.ndarray, size: tuple[int, int]) -> None:
    """Refuse a principal point more than one image size outside the image.

    Reliability D17: ``cx = -5000`` on a 640 px image is a typo or another camera's file.
    """
    w, h = size
    cx, cy = float(K[0, 2]), float(K[1, 2])
    if not (-w <= cx <= 2 * w and -h <= cy <= 2 * h):
        raise InvalidInputError(
            f"K: principal point ({cx:g}, {cy:g}) px is far outside the {w}x{h} image (expected within one image size of it)"
        )


class KCamera:
    """Base of cameras with a skew-free ``K (3, 3)`` and a ``size = (width, height)`` px."""

    _K: np.ndarray
    _size: tuple[int, int]
    name: str

    @property
    def K(self) -> np.ndarray:
        return self._K.copy()

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` px."""
        return self._size

    @property
    def fx(self) -> float:
        return float(self._K[0, 0])

    @property
    def fy(self) -> float:
        return float(self._K[1, 1])

    @property
    def cx(self) -> float:
        return float(self._K[0, 2])

    @property
    def cy(self) -> float:
        return float(self._K[1, 2])

    def in_image(self, uv: np.ndarray) -> np.ndarray:
        """``(N,)`` mask of pixels inside the image area ``[-0.5, w - 0.5) x [-0.5, h - 0.5)``."""
        w, h = self._size
        return (uv[:, 0] >= -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < h - 0.5)

    def _ros_dict(self, model: str, coefficients: np.ndarray) -> dict[str, Any]:
        """ROS ``camera_info`` layout with ``distortion_model`` and its coefficients."""
        w, h = self._size
        P = np.zeros((3, 4))
        P[:, :3] = self._K

        def mat(a: np.ndarray, rows: int, cols: int) -> dict[str, Any]:
            return {"rows": rows, "cols": cols, "data": [float(v) for v in np.ravel(a)]}

        return {
            "image_width": w,
            "image_height": h,
            "camera_name": self.name,
            "camera_matrix": mat(self._K, 3, 3),
            "distortion_model": model,
            "distortion_coefficients": mat(coefficients, 1, len(coefficients)),
            "rectification_matrix": mat(np.eye(3), 3, 3),
            "projection_matrix": mat(P, 3, 4),
        }
