"""Drawing on images: boxes, polygons and labels (BGR uint8 in, a new image out)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["draw_boxes", "draw_polygons", "id_colour"]


def id_colour(i: int) -> tuple[int, int, int]:
    """A distinct, stable BGR colour for identity ``i`` (hue steps of 37 of OpenCV's 180)."""
    import cv2

    hsv = np.uint8([[[(int(i) * 37) % 180, 230, 255]]])
    return tuple(int(c) for c in cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0])  # type: ignore[return-value]


def _label(img: np.ndarray, text: str, org: tuple[int, int], colour: tuple[int, int, int]) -> None:
    import cv2

    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)


def draw_boxes(
    image: np.ndarray,
    xyxy: np.ndarray,
    labels: Sequence[str] | None = None,
    colours: Sequence[tuple[int, int, int]] | tuple[int, int, int] = (0, 0, 255),
    thickness: int = 2,
) -> np.ndarray:
    """A copy of ``image`` with ``xyxy (N, 4)`` px boxes, optional text above each."""
    import cv2

    out = image.copy()
    boxes = np.round(np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)).astype(int)
    for k, (x1, y1, x2, y2) in enumerate(boxes.tolist()):
        c = colours[k] if isinstance(colours[0], tuple) else colours  # type: ignore[index]
        cv2.rectangle(out, (x1, y1), (x2, y2), c, thickness)
        if labels is not None:
            _label(out, labels[k], (x1, max(12, y1 - 4)), c)  # type: ignore[arg-type]
    return out


def draw_polygons(
    image: np.ndarray,
    polygons: Sequence[np.ndarray],
    labels: Sequence[str] | None = None,
    anchors: np.ndarray | None = None,
    colour: tuple[int, int, int] = (0, 255, 0),
    label_colour: tuple[int, int, int] = (0, 255, 255),
    thickness: int = 2,
) -> np.ndarray:
    """Return a copy of ``image`` with closed ``(K, 2)`` px polygons and optional labels.

    Labels are drawn at ``anchors`` (``(N, 2)`` px; default: each polygon's first vertex).
    """
    import cv2

    out = image.copy()
    for k, poly in enumerate(polygons):
        pts = np.round(np.asarray(poly, dtype=np.float64)).astype(np.int32)
        cv2.polylines(out, [pts], True, colour, thickness)
        if labels is not None:
            a = pts[0] if anchors is None else np.asarray(anchors[k])
            _label(out, labels[k], (int(a[0]), int(a[1])), label_colour)
    return out
