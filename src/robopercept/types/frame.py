"""``Frame``: one camera image with its time stamp."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import check_image

if TYPE_CHECKING:
    from robopercept.types.protocols import CameraModel

__all__ = ["Frame"]


@dataclass(frozen=True, eq=False)
class Frame:
    """An image ``(H, W)`` grey or ``(H, W, 3)`` **BGR** uint8, stamp in s, and its camera."""

    image: np.ndarray
    stamp: float = 0.0
    frame_id: str = "camera"
    camera: CameraModel | None = None
    index: int = 0

    def __post_init__(self) -> None:
        check_image(self.image, "Frame.image")
        if not np.isfinite(self.stamp):
            raise InvalidInputError(f"Frame.stamp: expected a finite time in s, got {self.stamp!r}")
        if self.camera is not None:
            w, h = self.camera.size
            if (w, h) != (self.image.shape[1], self.image.shape[0]):
                raise InvalidInputError(
                    f"Frame.camera: camera size {w}x{h} does not match image {self.image.shape[1]}x{self.image.shape[0]}"
                )

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in px."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    @property
    def gray(self) -> np.ndarray:
        """Greyscale ``(H, W)`` uint8 view or conversion."""
        if self.image.ndim == 2:
            return self.image
        import cv2

        return cv2.cvtColor(self.image, cv2.COLOR_BGR2GRAY)
