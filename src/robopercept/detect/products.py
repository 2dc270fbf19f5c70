"""Product detector: a per-pixel colour classifier's label map -> one blob per connected region.

Any classifier with ``predict_image(image) -> (H, W)`` labels (0 background, ``k + 1`` class
k) plugs in: :class:`robopercept.learn.pixel_classifier.PixelClassifier` (logistic regression,
SVM, k-NN, k-means) or :class:`robopercept.vision.color.HsvClassifier` (HSV thresholds).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.detect.base import DetectorBase
from robopercept.types import Detections

__all__ = ["LabelMapClassifier", "ProductDetector", "label_map_blobs"]


class LabelMapClassifier(Protocol):
    """Anything that labels every pixel of a BGR image (0 background, ``k + 1`` class k)."""

    def predict_image(self, image: np.ndarray) -> np.ndarray:
        """``(H, W)`` integer label map of ``image``."""
        ...


def label_map_blobs(
    labels: np.ndarray, n_classes: int, min_area: int = 150, open_px: int = 1
) -> Detections:
    """Connected regions of each label ``1..n_classes`` of an ``(H, W)`` label map, opened by ``open_px`` and at least ``min_area`` px, as Detections (``class_id`` = label - 1, ``mask``, ``data["area"]`` px, ``data["centroid"]`` uv px).

    The score is the region's fill of its box.
    """
    import cv2

    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise InvalidInputError(f"labels: expected an (H, W) label map, got shape {lab.shape}")
    kernel = np.ones((2 * open_px + 1,) * 2, np.uint8) if open_px > 0 else None
    boxes, cls, areas, cents, masks = [], [], [], [], []
    for c in range(1, n_classes + 1):
        m = (lab == c).astype(np.uint8)
        if not m.any():
            continue
        if kernel is not None:
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, kernel)
        _n, comp, stats, cent = cv2.connectedComponentsWithStats(m, connectivity=8)
        for i in np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= min_area) + 1:
            x, y, w, h, a = stats[i]
            boxes.append([x, y, x + w, y + h])
            cls.append(c - 1)
            areas.append(a)
            cents.append(cent[i])
            masks.append(comp == i)
    if not boxes:
        return Detections(
            np.zeros((0, 4)),
            class_id=np.zeros(0, np.int64),
            mask=np.zeros((0, *lab.shape), bool),
            data={"area": np.zeros(0), "centroid": np.zeros((0, 2))},
        )
    b = np.array(boxes, np.float64)
    area = np.array(areas, np.float64)
    fill = area / np.maximum((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]), 1.0)
    return Detections(
        b,
        score=fill,
        class_id=np.array(cls, np.int64),
        mask=np.stack(masks),
        data={"area": area, "centroid": np.array(cents, np.float64)},
    )


@dataclass(frozen=True)
class ProductDetector(DetectorBase):
    """Products of ``classes`` (names, in label order) found by ``classifier``'s label map.

    ``data["class_name"]`` names each detection.
    """

    classifier: Any
    classes: Sequence[str]
    min_area: int = 150
    open_px: int = 1

    columns: ClassVar[dict[str, Any]] = {
        "area": np.float64,
        "centroid": (np.float64, (2,)),
        "class_name": object,
    }
    needs_color: ClassVar[bool] = True
    what: ClassVar[str] = "product detection"

    def __post_init__(self) -> None:
        if not callable(getattr(self.classifier, "predict_image", None)):
            raise InvalidInputError(
                f"classifier: expected an object with predict_image(image), got {type(self.classifier).__name__}"
            )
        if not len(self.classes):
            raise InvalidInputError("classes: expected at least one product class name")

    def _detect(self, image: np.ndarray) -> Detections:
        labels = self.classifier.predict_image(image)
        d = label_map_blobs(labels, len(self.classes), self.min_area, self.open_px)
        d.data["class_name"] = np.array([self.classes[c] for c in d.class_id], dtype=object)
        return d
