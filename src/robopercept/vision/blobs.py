"""Blobs from binary masks: connected components with stats and shape priors, optional
splitting of touching blobs (distance transform + watershed)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.types import Detections

__all__ = ["BlobFilter", "find_blobs", "label_boxes", "label_moments", "split_touching"]

_DIAGONAL_STEP = float(np.float32(np.sqrt(2.0)))


@dataclass(frozen=True)
class BlobFilter:
    """Priors: area px², aspect (w / h), fill (area / box area), circularity 4 pi A / P²."""

    min_area: float = 20.0
    max_area: float = np.inf
    min_aspect: float = 0.0
    max_aspect: float = np.inf
    min_fill: float = 0.0
    min_circularity: float = 0.0


def split_touching(mask: np.ndarray, min_distance: float = 0.5) -> np.ndarray:
    """Label image ``(H, W)`` int32 where touching convex blobs are separated by watershed on the
    distance transform (seeds: maxima above ``min_distance`` x the blob's largest distance)."""
    import cv2

    if not isinstance(mask, np.ndarray) or mask.ndim != 2 or mask.dtype.kind not in "biu":
        raise InvalidInputError(
            f"mask: expected a (H, W) bool or integer mask, got "
            f"{getattr(mask, 'dtype', type(mask).__name__)} {getattr(mask, 'shape', '')}"
        )
    m = (mask != 0).astype(np.uint8)
    dist = cv2.distanceTransform(m, cv2.DIST_L2, 5)
    n, labels = cv2.connectedComponents(m)
    seeds = np.zeros_like(labels)
    k = 1
    for i in range(1, n):
        comp = labels == i
        dmax = dist[comp].max()
        peaks = (comp & (dist >= min_distance * dmax)).astype(np.uint8)
        _, pl = cv2.connectedComponents(peaks)
        for j in range(1, pl.max() + 1):
            seeds[pl == j] = k
            k += 1
    markers = seeds.astype(np.int32)
    markers[(m == 0)] = 0
    unknown = (m > 0) & (seeds == 0)
    markers = markers + 1
    markers[unknown] = 0
    ws = cv2.watershed(cv2.cvtColor(m * 255, cv2.COLOR_GRAY2BGR), markers)
    out = np.where(ws > 1, ws - 1, 0).astype(np.int32)
    out[m == 0] = 0
    return out


def label_boxes(fg: np.ndarray, labels: np.ndarray, n: int) -> tuple[np.ndarray, ...]:
    """Per label ``0..n-1`` of ``labels`` (``n, labels = cv2.connectedComponents(fg, connectivity=8)``
    of a ``(H, W)`` uint8 0/1 mask ``fg``): box ``(n, 4)`` int64 (x, y, w, h), outer perimeter
    ``(n,)`` px (equal to ``cv2.arcLength`` of the blob's outer contour) and one pixel ``(n, 2)``
    int (u, v) of each blob.

    One external-contour pass over the whole mask (each contour belongs to the label under its
    first point); labels inside another's hole come from further passes over only those labels.
    """
    import cv2

    box = np.zeros((n, 4), np.int64)
    perim = np.zeros(n)
    seed = np.zeros((n, 2), np.int64)
    seen = np.zeros(n, bool)
    seen[0] = True
    src = fg
    while True:
        cs, _ = cv2.findContours(src, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not cs:  # unreachable for a labelling of fg; a guard against looping
            break
        lens = np.fromiter(map(len, cs), np.int64, len(cs))
        pts = np.concatenate(cs).reshape(-1, 2)
        starts = np.cumsum(lens) - lens
        lab = labels[pts[starts, 1], pts[starts, 0]]
        nxt = np.arange(1, len(pts) + 1)
        nxt[starts + lens - 1] = starts
        # a compressed run is axis-aligned (k px) or diagonal (k steps of sqrt 2, which
        # cv2.arcLength rounds to float32 per step)
        px, py = pts[:, 0], pts[:, 1]
        dx, dy = np.abs(px[nxt] - px), np.abs(py[nxt] - py)
        run = np.where((dx == 0) | (dy == 0), dx + dy, dx * _DIAGONAL_STEP)
        perim[lab] = np.add.reduceat(run, starts)
        lo = np.minimum.reduceat(pts, starts)
        box[lab, :2] = lo
        box[lab, 2:] = np.maximum.reduceat(pts, starts) - lo + 1
        seed[lab] = pts[starts]
        seen[lab] = True
        if seen.all():
            return box, perim, seed
        src = (~seen)[labels].view(np.uint8)
    return box, perim, seed


def label_moments(
    fg: np.ndarray, labels: np.ndarray, box: np.ndarray, seed: np.ndarray, which: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel count ``(n,)`` and centroid ``(n, 2)`` (u, v, px) of the labels ``which`` (others 0).

    ``fg``, ``labels`` as for :func:`label_boxes`, ``box`` and ``seed`` its results. From row and
    column sums inside the boxes when those are small against the image, else from OpenCV's
    statistics pass.
    """
    import cv2

    n = len(box)
    area, cents = np.zeros(n), np.zeros((n, 2))
    x, y, w, h = (box[which, k] for k in range(4))
    # a box costs ~10 us + ~1 ns/px, the statistics pass ~4 ns per image pixel
    if len(which) * 2500 + int((w * h).sum()) >= labels.size:
        # its own labelling: the same blobs, numbered independently (mapped by one pixel each)
        _, lab2, st, ce = cv2.connectedComponentsWithStats(fg, connectivity=8)
        to2 = lab2[seed[which, 1], seed[which, 0]]
        area[which] = st[to2, 4]
        cents[which] = ce[to2]
        return area, cents
    # a box that meets no other blob's box holds only its blob: the mask itself is its blob
    bx0, by0, bx1, by1 = box[1:, 0], box[1:, 1], box[1:, 0] + box[1:, 2], box[1:, 1] + box[1:, 3]
    meets = (
        (x[:, None] < bx1)
        & (bx0 < (x + w)[:, None])
        & (y[:, None] < by1)
        & (by0 < (y + h)[:, None])
    ).sum(axis=1) > 1
    for j, x0, y0, w0, h0, alone in zip(which, x, y, w, h, ~meets, strict=True):
        sub = fg[y0 : y0 + h0, x0 : x0 + w0]
        if not alone:
            sub = (labels[y0 : y0 + h0, x0 : x0 + w0] == j).view(np.uint8)
        cs = cv2.reduce(sub, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[0]
        rs = cv2.reduce(sub, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0]
        a = area[j] = cs.sum()
        cents[j] = (cs @ np.arange(w0) / a + x0, rs @ np.arange(h0) / a + y0)
    return area, cents


def find_blobs(
    mask: np.ndarray, prior: BlobFilter | None = None, split: bool = False
) -> Detections:
    """Blobs of a bool mask as :class:`Detections` with ``data`` columns ``area``, ``centroid``
    (uv), ``fill``, ``circularity``; blobs failing ``prior`` are dropped."""
    import cv2

    m = np.asarray(mask)
    if m.ndim != 2 or m.dtype != bool:
        raise InvalidInputError(f"mask: expected a (H, W) bool mask, got {m.dtype} {m.shape}")
    pr = BlobFilter() if prior is None else prior
    if split:
        from scipy import ndimage

        labels = split_touching(m)
        n = int(labels.max()) + 1
        box = np.zeros((n, 4), np.int64)
        cents = np.zeros((n, 2))
        area = np.bincount(labels.ravel(), minlength=n).astype(np.float64)
        ys, xs = np.indices(labels.shape, sparse=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            cents[:, 0] = (
                np.bincount(labels.ravel(), np.broadcast_to(xs, labels.shape).ravel(), n) / area
            )
            cents[:, 1] = (
                np.bincount(labels.ravel(), np.broadcast_to(ys, labels.shape).ravel(), n) / area
            )
        for i, sl in enumerate(ndimage.find_objects(labels), 1):
            if sl is not None:
                box[i] = [
                    sl[1].start,
                    sl[0].start,
                    sl[1].stop - sl[1].start,
                    sl[0].stop - sl[0].start,
                ]
        perim = np.zeros(n)  # split blobs touch: each is traced alone below
    else:
        # labels without OpenCV's statistics (a quarter of the cost of the call with them): the
        # boxes and perimeters come from one contour pass, areas and centroids per candidate
        fg = np.ascontiguousarray(m).view(np.uint8)
        n, labels = cv2.connectedComponents(fg, connectivity=8)
        box, perim, seed = label_boxes(fg, labels, n)
    x, y, w, h = (box[1:, k] for k in range(4))
    with np.errstate(invalid="ignore", divide="ignore"):
        aspect = w / h
    # the box priors on all blobs at once; a blob has at most w * h pixels
    pre = np.flatnonzero(
        (w > 0) & (w * h >= pr.min_area) & (aspect >= pr.min_aspect) & (aspect <= pr.max_aspect)
    )
    if not split:
        area, cents = label_moments(fg, labels, box, seed, pre + 1)
    a = area[1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        fill = a / (w * h)
    cand = pre[
        (a[pre] > 0)
        & (a[pre] >= pr.min_area)
        & (a[pre] <= pr.max_area)
        & (fill[pre] >= pr.min_fill)
    ]
    for j in cand[perim[cand + 1] == 0] if split else ():
        x0, y0, w0, h0 = int(x[j]), int(y[j]), int(w[j]), int(h[j])
        comp = (labels[y0 : y0 + h0, x0 : x0 + w0] == j + 1).view(np.uint8)
        cs, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        perim[j + 1] = sum(cv2.arcLength(c, True) for c in cs)
    circ = 4 * np.pi * a[cand] / np.maximum(perim[cand + 1], 1.0) ** 2
    keep = cand[circ >= pr.min_circularity]
    circ = circ[circ >= pr.min_circularity]
    if not len(keep):
        return Detections(
            np.zeros((0, 4)),
            data={
                "area": np.zeros(0),
                "centroid": np.zeros((0, 2)),
                "fill": np.zeros(0),
                "circularity": np.zeros(0),
            },
        )
    xyxy = np.column_stack([x[keep], y[keep], x[keep] + w[keep], y[keep] + h[keep]])
    return Detections(
        xyxy.astype(np.float64),
        data={
            "area": a[keep],
            "centroid": cents[keep + 1],
            "fill": fill[keep],
            "circularity": np.minimum(circ, 1.0),
        },
    )
