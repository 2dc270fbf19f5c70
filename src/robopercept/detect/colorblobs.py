"""Saturated-colour blob detector: HSV threshold, hue quantisation, connected components.

Each hue bin is segmented separately, so touching objects of different colours stay separate
blobs. The fuller blob-detection toolbox (priors, watershed splitting) belongs to
``vision/blobs``; this detector is the simple, fast one the tracking pipeline uses by default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.detect.base import DetectorBase
from robopercept.types import Detections
from robopercept.vision.blobs import label_boxes, label_moments

__all__ = ["ColorBlobDetector"]


@dataclass(frozen=True)
class ColorBlobDetector(DetectorBase):
    """Blobs of pixels with saturation >= ``min_saturation`` and value >= ``min_value`` (0..255),
    split by ``hue_bins`` hue ranges; blobs smaller than ``min_area`` px are dropped. The score
    grows with the blob area (``0.5`` at ``min_area``, ``1`` at ``4 * min_area`` and above).
    Blobs come ordered by hue bin, then box top, then box left.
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

    def __post_init__(self) -> None:
        if not 1 <= int(self.hue_bins) <= 180:
            raise InvalidInputError(
                f"ColorBlobDetector.hue_bins: expected 1..180 (OpenCV hues are 0..179), got "
                f"{self.hue_bins!r}"
            )

    def _hue_lut(self) -> np.ndarray:
        """OpenCV hue (0..179) -> bin + 1, ``(256,)`` uint8."""
        h = np.arange(256)
        return (((h + 180 // (2 * self.hue_bins)) % 180) * self.hue_bins // 180 + 1).astype(
            np.uint8
        )

    def _detect(self, image: np.ndarray) -> Detections:
        import cv2

        if image.ndim == 2:  # documented: a grey image has no saturated colour
            return self.empty()
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        sat = cv2.inRange(hsv, (0, self.min_saturation, self.min_value), (255, 255, 255))
        # one code image: hue bin + 1 where saturated, else 0 (shifted so that red, hue ~0 /
        # ~180, falls in one bin)
        code = cv2.bitwise_and(cv2.LUT(np.ascontiguousarray(hsv[..., 0]), self._hue_lut()), sat)
        count = cv2.calcHist([code], [0], None, [self.hue_bins + 1], [0, self.hue_bins + 1])
        r = self.open_px
        kernel = np.ones((2 * r + 1,) * 2, np.uint8) if r > 0 else None
        H, W = code.shape
        boxes, areas, bins, masks = [], [], [], []
        for b in np.flatnonzero(count.ravel()[1:]):
            mask = cv2.compare(code, int(b) + 1, cv2.CMP_EQ)
            # each bin inside its pixels' box padded by r: an opened pixel in the box depends on
            # erosions within r of it, which are 0 outside the box (the pixel itself is 0), so
            # the blobs equal those of the whole image, labelled on a fraction of it
            bx, by, bw, bh = cv2.boundingRect(mask)
            x0, y0, x1, y1 = (
                max(bx - r, 0),
                max(by - r, 0),
                min(bx + bw + r, W),
                min(by + bh + r, H),
            )
            sub = mask[y0:y1, x0:x1]
            if kernel is not None:
                sub = cv2.morphologyEx(sub, cv2.MORPH_OPEN, kernel)
            sub = cv2.min(sub, 1)
            n, cc = cv2.connectedComponents(sub, connectivity=8)
            box, _, seed = label_boxes(sub, cc, n)
            pre = np.flatnonzero(box[:, 2] * box[:, 3] >= self.min_area)
            pre = pre[pre > 0]
            area, _ = label_moments(sub, cc, box, seed, pre)
            keep = pre[area[pre] >= self.min_area]
            st = np.column_stack([box[keep], area[keep]]).astype(np.int64)
            if self.masks:
                for k in keep:
                    full = np.zeros((H, W), bool)
                    full[y0:y1, x0:x1] = cc == k
                    masks.append(full)
            if len(st):
                x, y, w, h = st[:, 0] + x0, st[:, 1] + y0, st[:, 2], st[:, 3]
                boxes.append(np.column_stack([x, y, x + w, y + h]).astype(np.float64))
                areas.append(st[:, cv2.CC_STAT_AREA].astype(np.float64))
                bins.append(np.full(len(st), int(b)))
        if not boxes:
            return self.empty()
        # in a documented order (by hue bin, then top, then left), not OpenCV's label order
        box, area, hue = np.concatenate(boxes), np.concatenate(areas), np.concatenate(bins)
        order = np.lexsort((box[:, 0], box[:, 1], hue))
        box, area, hue = box[order], area[order], hue[order]
        score = np.clip(0.5 + 0.5 * (area - self.min_area) / (3.0 * self.min_area), 0.5, 1.0)
        return Detections(
            box,
            score=score,
            class_id=np.zeros(len(area), dtype=np.int64),
            mask=np.stack(masks)[order] if self.masks else None,
            data={"area": area, "hue_bin": hue.astype(np.int64)},
        )
