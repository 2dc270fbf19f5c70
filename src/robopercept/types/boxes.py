"""Box operations shared by detectors, trackers and metrics: IoU, GIoU, NMS, format conversions.

Formats (all in px, rows are boxes): ``xyxy`` = (x1, y1, x2, y2) corners, ``xywh`` = (x1, y1,
width, height) as in COCO and MOTChallenge, ``cxcywh`` = (centre x, centre y, width, height) as
in YOLO. Batches are ``(N, 4)`` float64.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "box_area",
    "box_giou",
    "box_iou",
    "cxcywh_to_xyxy",
    "nms",
    "xywh_to_xyxy",
    "xyxy_to_cxcywh",
    "xyxy_to_xywh",
]

_EPS = np.finfo(np.float64).eps


def _rows(b: np.ndarray) -> np.ndarray:
    return np.asarray(b, dtype=np.float64).reshape(-1, 4)


def box_area(xyxy: np.ndarray) -> np.ndarray:
    """Areas ``(N,)`` px² of ``xyxy (N, 4)`` boxes (0 for degenerate boxes)."""
    b = _rows(xyxy)
    return np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)


def _inter_union(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    wh = np.clip(rb - lt, 0, None)
    inter = wh[..., 0] * wh[..., 1]
    union = box_area(a)[:, None] + box_area(b)[None, :] - inter
    return inter, union


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU matrix ``(N, M)`` of ``xyxy`` boxes ``a (N, 4)`` and ``b (M, 4)`` (0: empty union)."""
    a, b = _rows(a), _rows(b)
    inter, union = _inter_union(a, b)
    out = np.zeros_like(inter)
    np.divide(inter, union, out=out, where=union > _EPS)
    return out


def box_giou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Generalised IoU ``(N, M)`` in [-1, 1] (Rezatofighi et al. 2019).

    IoU minus the fraction of the smallest enclosing box not covered by the union.
    """
    a, b = _rows(a), _rows(b)
    inter, union = _inter_union(a, b)
    iou = np.zeros_like(inter)
    np.divide(inter, union, out=iou, where=union > _EPS)
    lt = np.minimum(a[:, None, :2], b[None, :, :2])
    rb = np.maximum(a[:, None, 2:], b[None, :, 2:])
    wh = np.clip(rb - lt, 0, None)
    hull = wh[..., 0] * wh[..., 1]
    frac = np.zeros_like(hull)
    np.divide(hull - union, hull, out=frac, where=hull > _EPS)
    return iou - frac


def nms(
    xyxy: np.ndarray,
    score: np.ndarray,
    iou: float = 0.45,
    class_id: np.ndarray | None = None,
) -> np.ndarray:
    """Indices ``(K,)`` kept by greedy non-maximum suppression, best score first.

    A box is dropped when its IoU with a kept, higher-scoring box exceeds ``iou``; with
    ``class_id`` only boxes of the same class suppress each other (batched NMS). OpenCV's
    ``cv2.dnn.NMSBoxes`` / ``NMSBoxesBatched`` do the work.
    """
    import cv2

    b = _rows(xyxy)
    s = np.asarray(score, dtype=np.float64).reshape(-1)
    if len(b) == 0:
        return np.zeros(0, dtype=np.int64)
    wh = xyxy_to_xywh(b).tolist()
    # OpenCV keeps scores above a threshold >= 0: shift (order-preserving) so none is filtered
    shifted = (s - s.min() + 1.0).tolist()
    if class_id is None:
        idx = cv2.dnn.NMSBoxes(wh, shifted, 0.0, float(iou))
    else:
        cid = np.asarray(class_id).reshape(-1).astype(int).tolist()
        idx = cv2.dnn.NMSBoxesBatched(wh, shifted, cid, 0.0, float(iou))
    return np.asarray(idx, dtype=np.int64).reshape(-1)


def xyxy_to_xywh(xyxy: np.ndarray) -> np.ndarray:
    """``(x1, y1, x2, y2)`` -> ``(x1, y1, w, h)``."""
    b = _rows(xyxy)
    return np.column_stack([b[:, :2], b[:, 2:] - b[:, :2]])


def xywh_to_xyxy(xywh: np.ndarray) -> np.ndarray:
    """``(x1, y1, w, h)`` -> ``(x1, y1, x2, y2)``."""
    b = _rows(xywh)
    return np.column_stack([b[:, :2], b[:, :2] + b[:, 2:]])


def xyxy_to_cxcywh(xyxy: np.ndarray) -> np.ndarray:
    """``(x1, y1, x2, y2)`` -> ``(cx, cy, w, h)``."""
    b = _rows(xyxy)
    return np.column_stack([0.5 * (b[:, :2] + b[:, 2:]), b[:, 2:] - b[:, :2]])


def cxcywh_to_xyxy(cxcywh: np.ndarray) -> np.ndarray:
    """``(cx, cy, w, h)`` -> ``(x1, y1, x2, y2)``."""
    b = _rows(cxcywh)
    half = 0.5 * b[:, 2:]
    return np.column_stack([b[:, :2] - half, b[:, :2] + half])
