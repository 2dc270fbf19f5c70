"""Background models behind one interface: ``apply(image) -> (H, W) bool foreground``.

``mean`` (running average over ~n frames), ``median`` (median of the last n frames, robust to
periodic motion), OpenCV ``mog2`` (with shadow detection) and the contrib ``mog`` / ``cnt``
(``cv2.bgsegm``). Pixels whose difference exceeds ``threshold`` are foreground; shadows (MOG2)
are dropped; an opening then closing with a ``morph`` px kernel cleans the mask.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import check_image

__all__ = ["BackgroundModel"]

METHODS = ("mean", "median", "mog2", "mog", "cnt")


class BackgroundModel:
    def __init__(
        self,
        method: str = "mog2",
        n: int = 30,
        threshold: float = 25.0,
        morph: int = 3,
        shadows: bool = True,
    ) -> None:
        import cv2

        if method not in METHODS:
            raise InvalidInputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
        if n < 1 or threshold <= 0 or morph < 0:
            raise InvalidInputError(
                f"BackgroundModel: expected n >= 1, threshold > 0, morph >= 0, got {n}, {threshold}, {morph}"
            )
        self.method, self.n, self.threshold, self.morph, self.shadows = (
            method,
            n,
            float(threshold),
            morph,
            shadows,
        )
        self._mean: np.ndarray | None = None
        self._hist: deque[np.ndarray] = deque(maxlen=n)
        self._size: tuple[int, ...] | None = None
        if method == "mog2":
            self._cv = cv2.createBackgroundSubtractorMOG2(
                history=n, varThreshold=threshold, detectShadows=shadows
            )
        elif method == "mog":
            self._cv = cv2.bgsegm.createBackgroundSubtractorMOG(history=n)
        elif method == "cnt":
            self._cv = cv2.bgsegm.createBackgroundSubtractorCNT(
                minPixelStability=max(1, n // 2), maxPixelStability=n * 2
            )
        else:
            self._cv = None
        self._kernel = np.ones((morph, morph), np.uint8) if morph > 1 else None

    def apply(self, image: np.ndarray) -> np.ndarray:
        """Update the model with ``image`` (grey or BGR uint8) and return its foreground mask."""
        import cv2

        check_image(image)
        if self._size is None:
            self._size = image.shape
        elif image.shape != self._size:
            raise InvalidInputError(
                f"image: expected shape {self._size} like the previous frames, got {image.shape}"
            )
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if self._cv is not None:
            raw = self._cv.apply(image)
            fg = raw == 255 if self.shadows else raw > 0  # MOG2 marks shadows 127
        elif self.method == "mean":
            g = gray.astype(np.float32)
            if self._mean is None:
                self._mean = g.copy()
            fg = np.abs(g - self._mean) > self.threshold
            cv2.accumulateWeighted(g, self._mean, 1.0 / self.n)
        else:
            self._hist.append(gray)
            med = np.median(np.stack(self._hist), axis=0)
            fg = np.abs(gray.astype(np.float32) - med) > self.threshold
        m = fg.astype(np.uint8)
        if self._kernel is not None:
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, self._kernel)
            m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, self._kernel)
        return m.astype(bool)
