"""Saturated-colour blob detector: HSV threshold, hue quantisation, connected components.

Each hue bin is segmented separately, so touching objects of different colours stay separate
blobs. The fuller blob-detection toolbox (priors, watershed splitting) belongs to
``vision/blobs``; this detector is the simple, fast one the tracking pipeline uses by default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from robopercept.detect.base import DetectorBase
from robopercept.types import Detections

__all__ = ["ColorBlobDetector"]


@dataclass(frozen=True)
class ColorBlobDetector(DetectorBase):
    """Blobs of pixels with saturation >= ``min_saturation`` and value >= ``min_value`` (0..255),
    split by ``hue_bins`` hue ranges; blobs smaller than ``min_area`` px are dropped. The score
    grows with the blob area (``0.5`` at ``min_area``, ``1`` at ``4 * min_area`` and above).
    ``masks=True`` adds each blob's ``mask`` (e.g. painted blocks as instances for the tower
    fit, ``make_detector("colour-blocks")``)."""

    min_saturation: int = 90
    min_value: int = 50
    hue_bins: int = 12
    min_area: int = 60
    open_px: int = 1
    masks: bool = False

    columns: ClassVar[dict[str, Any]] = {"area": np.float64, "hue_bin": np.int64}
    what: ClassVar[str] = "colour blob detection"

    def _detect(self, image: np.ndarray) -> Detections:
        import cv2

        if image.ndim == 2:  # documented: a grey image has no saturated colour
            return self.empty()
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        sat = (hsv[..., 1] >= self.min_saturation) & (hsv[..., 2] >= self.min_value)
        # shift so that red (hue ~0 / ~180) falls in one bin
        hue_bin = (
            ((hsv[..., 0].astype(np.int32) + 180 // (2 * self.hue_bins)) % 180)
            * self.hue_bins
            // 180
        )
        kernel = np.ones((2 * self.open_px + 1,) * 2, np.uint8) if self.open_px > 0 else None
        boxes, areas, bins, masks = [], [], [], []
        for b in np.unique(hue_bin[sat]):
            mask = (sat & (hue_bin == b)).astype(np.uint8)
            if kernel is not None:
                mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
            _, cc, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
            keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= self.min_area) + 1
            st = stats[keep]
            if self.masks:
                masks.extend(cc == k for k in keep)
            if len(st):
                x, y, w, h = st[:, 0], st[:, 1], st[:, 2], st[:, 3]
                boxes.append(np.column_stack([x, y, x + w, y + h]).astype(np.float64))
                areas.append(st[:, cv2.CC_STAT_AREA].astype(np.float64))
                bins.append(np.full(len(st), int(b)))
        if not boxes:
            return self.empty()
        area = np.concatenate(areas)
        score = np.clip(0.5 + 0.5 * (area - self.min_area) / (3.0 * self.min_area), 0.5, 1.0)
        return Detections(
            np.concatenate(boxes),
            score=score,
            class_id=np.zeros(len(area), dtype=np.int64),
            mask=np.stack(masks) if self.masks else None,
            data={"area": area, "hue_bin": np.concatenate(bins).astype(np.int64)},
        )
