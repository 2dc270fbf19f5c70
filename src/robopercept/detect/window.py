"""Window detector: blur -> Canny (given or automatic thresholds) -> dilation -> contours ->
``approxPolyDP`` -> filters (4..6 vertices, circularity 4 pi A / P² <= 0.95, minimum area and side,
aspect ratio, convexity, not touching the border) -> polygon, centre, pixel area and a rectangularity score.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from robopercept.detect.base import DetectorBase
from robopercept.types import Detections
from robopercept.types.boxes import box_iou

__all__ = ["WindowDetector"]


@dataclass(frozen=True)
class WindowDetector(DetectorBase):
    """Window-like quadrilaterals (and up to 6-gons) from Canny contours; ``polygon`` per window,
    ``data['area_px']`` and ``data['centre']`` (px)."""

    blur: int = 5
    canny: tuple[int, int] | None = None  # None: 0.67 and 1.33 x the median grey level
    dilate: int = 3
    min_area_px: float = 600.0
    min_side_px: float = 25.0
    aspect: tuple[float, float] = (0.25, 2.5)  # width / height of the minimum-area rectangle
    max_area_frac: float = 0.5
    vertices: tuple[int, int] = (4, 6)
    max_circularity: float = 0.95
    min_convexity: float = 0.9
    epsilon_frac: float = 0.03
    border_px: int = 2
    nms_iou: float = 0.5
    refine: bool = (
        True  # sub-pixel corners of quadrilaterals (the dilated contour sits ~2 px inside)
    )

    @staticmethod
    def _refine_quad(gray: np.ndarray, quad: np.ndarray, perimeter: float) -> np.ndarray:
        """Move the 4 corners to the sub-pixel corner of the image structure (window <= 40 %
        of the shortest side so neighbouring corners are not reached)."""
        import cv2

        side = min(np.linalg.norm(quad - np.roll(quad, -1, axis=0), axis=1))
        win = int(np.clip(0.2 * side, 2, 7))
        pts = quad.astype(np.float32).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
        ref = (
            cv2.cornerSubPix(gray, pts, (win, win), (-1, -1), crit)
            .reshape(-1, 2)
            .astype(np.float64)
        )
        moved = np.linalg.norm(ref - quad, axis=1)
        return np.where((moved < max(3.0, 0.05 * perimeter))[:, None], ref, quad)

    columns: ClassVar[dict[str, Any]] = {"area_px": np.float64, "centre": (np.float64, (2,))}
    min_side: ClassVar[int] = 8
    what: ClassVar[str] = "window detection"

    def empty(self) -> Detections:
        """No windows (an empty ``polygon`` list and the ``data`` columns)."""
        d = super().empty()
        d.polygon = []
        return d

    def _detect(self, image: np.ndarray) -> Detections:
        import cv2

        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        gray_raw = gray
        if self.blur > 1:
            gray = cv2.GaussianBlur(gray, (self.blur | 1, self.blur | 1), 0)
        if self.canny is None:
            med = float(np.median(gray))
            lo, hi = int(max(0, 0.67 * med)), int(min(255, 1.33 * med))
        else:
            lo, hi = self.canny
        edges = cv2.Canny(gray, lo, hi)
        if self.dilate > 1:
            edges = cv2.dilate(edges, np.ones((self.dilate, self.dilate), np.uint8))
        contours, _ = cv2.findContours(edges, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
        H, W = gray.shape
        polys, boxes, areas, scores = [], [], [], []
        for c in contours:
            area = cv2.contourArea(c)
            if area < self.min_area_px or area > self.max_area_frac * H * W:
                continue
            peri = cv2.arcLength(c, True)
            approx = cv2.approxPolyDP(c, self.epsilon_frac * peri, True).reshape(-1, 2)
            if not self.vertices[0] <= len(approx) <= self.vertices[1]:
                continue
            a_poly = cv2.contourArea(approx.astype(np.float32))
            p_poly = cv2.arcLength(approx.astype(np.float32), True)
            if a_poly <= 0 or 4 * np.pi * a_poly / p_poly**2 > self.max_circularity:
                continue
            hull = cv2.convexHull(approx.astype(np.float32))
            if a_poly / max(cv2.contourArea(hull), 1e-9) < self.min_convexity:
                continue
            x, y, w, h = cv2.boundingRect(approx.astype(np.int32))
            if (
                x <= self.border_px
                or y <= self.border_px
                or x + w >= W - self.border_px
                or y + h >= H - self.border_px
            ):
                continue
            if len(approx) == 4 and self.refine:
                approx = self._refine_quad(gray_raw, approx.astype(np.float64), peri)
                a_poly = cv2.contourArea(approx.astype(np.float32))
            rect = cv2.minAreaRect(approx.astype(np.float32))
            rw, rh = rect[1]
            if min(rw, rh) < self.min_side_px:
                continue
            ar = w / max(h, 1)
            if not self.aspect[0] <= ar <= self.aspect[1]:
                continue
            polys.append(approx.astype(np.float64))
            boxes.append([x, y, x + w, y + h])
            areas.append(a_poly)
            scores.append(min(1.0, a_poly / max(rect[1][0] * rect[1][1], 1e-9)))
        if not boxes:
            return self.empty()
        boxes_a, scores_a, areas_a = np.array(boxes, float), np.array(scores), np.array(areas)
        # dilated edges give an outer and an inner contour per window: keep the inner (tighter)
        # one, i.e. suppress overlapping larger contours, then classic NMS by score
        order = np.argsort(areas_a)
        keep: list[int] = []
        iou = box_iou(boxes_a, boxes_a)
        for i in order:
            if all(iou[i, j] < self.nms_iou for j in keep):
                keep.append(int(i))
        keep_arr = np.array(sorted(keep))
        polys_k = [polys[i] for i in keep_arr]
        centres = np.array([p.mean(axis=0) for p in polys_k])
        return Detections(
            boxes_a[keep_arr],
            score=scores_a[keep_arr],
            polygon=polys_k,
            data={"area_px": areas_a[keep_arr], "centre": centres},
        )
