"""COCO run-length masks without ``pycocotools``.

COCO's RLE runs over the mask in column-major order, starting with a run of zeros;
``counts`` is either a list of ints (uncompressed) or COCO's compressed string (5-bit groups,
differences to the count two back). :func:`rle_from_polygons` rasterises polygons with the
COCO API's rule (5x supersampled boundary, pixel centres) so masks and areas equal the ones
``pycocotools`` computes, bit for bit (tested on random polygons).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from robopercept.core.errors import InvalidInputError

__all__ = [
    "decode_counts",
    "encode_counts",
    "flat_mask",
    "polygons_from_mask",
    "rle_area",
    "rle_decode",
    "rle_encode",
    "rle_from_polygons",
    "segmentation_mask",
]


def decode_counts(s: str | bytes) -> np.ndarray:
    """Run lengths ``(M,)`` int64 from COCO's compressed counts string."""
    b = np.frombuffer(s.encode("ascii") if isinstance(s, str) else bytes(s), np.uint8)
    c = b.astype(np.int64) - 48
    if c.size and (c.min() < 0 or c.max() > 63 or c[-1] & 0x20):
        raise InvalidInputError(f"RLE counts: not a COCO compressed string: {s[:40]!r}")
    ends = np.flatnonzero((c & 0x20) == 0)  # last character of each number
    starts = np.concatenate([[0], ends[:-1] + 1])
    k = np.arange(c.size) - np.repeat(starts, ends - starts + 1)  # 5-bit group index
    x = np.zeros(ends.size, np.int64)
    np.add.at(x, np.repeat(np.arange(ends.size), ends - starts + 1), (c & 0x1F) << (5 * k))
    nbits = 5 * (ends - starts + 1)
    neg = (c[ends] & 0x10) != 0
    x[neg] |= -(np.int64(1) << nbits[neg])
    # counts after the third are differences to the count two back: two running sums
    out = x.copy()
    if out.size > 3:
        out[3::2] += np.cumsum(x[3::2]) - x[3::2] + x[1]
    if out.size > 4:
        out[4::2] += np.cumsum(x[4::2]) - x[4::2] + x[2]
    if out.size and out.min() < 0:
        raise InvalidInputError(f"RLE counts: negative run length in {s[:40]!r}")
    return out


def encode_counts(counts: Sequence[int] | np.ndarray) -> str:
    """COCO's compressed string of run lengths ``counts``."""
    cnt = np.asarray(counts, np.int64)
    out = []
    for i, v in enumerate(cnt):
        x = int(v - cnt[i - 2]) if i > 2 else int(v)
        more = True
        while more:
            c = x & 0x1F
            x >>= 5
            more = x != -1 if c & 0x10 else x != 0
            if more:
                c |= 0x20
            out.append(chr(c + 48))
    return "".join(out)


def _counts(rle: dict[str, Any]) -> tuple[np.ndarray, int, int]:
    try:
        h, w = (int(v) for v in rle["size"])
        counts = rle["counts"]
    except (KeyError, TypeError, ValueError):
        raise InvalidInputError(f"RLE: needs 'size' [h, w] and 'counts', got {rle!r:.80}") from None
    cnt = (
        decode_counts(counts)
        if isinstance(counts, str | bytes)
        else np.asarray(counts, dtype=np.int64).ravel()
    )
    if cnt.size and (cnt.min() < 0 or cnt.sum() != h * w):
        raise InvalidInputError(f"RLE: run lengths sum to {int(cnt.sum())}, size is {h}x{w}")
    return cnt, h, w


def _runs_to_flat(cnt: np.ndarray) -> np.ndarray:
    """Column-major flat bool mask from run lengths."""
    values = np.zeros(cnt.size, bool)
    values[1::2] = True
    return np.repeat(values, cnt)


def rle_decode(rle: dict[str, Any]) -> np.ndarray:
    """The ``(H, W)`` bool mask of a COCO RLE (compressed or list counts)."""
    cnt, h, w = _counts(rle)
    return _runs_to_flat(cnt).reshape(w, h).T if cnt.size else np.zeros((h, w), bool)


def rle_encode(mask: np.ndarray) -> dict[str, Any]:
    """COCO compressed RLE ``{"size": [h, w], "counts": str}`` of an ``(H, W)`` mask."""
    m = np.asarray(mask)
    if m.ndim != 2:
        raise InvalidInputError(f"mask: expected (H, W), got shape {m.shape}")
    flat = m.T.ravel().astype(bool)
    change = np.flatnonzero(np.diff(flat.astype(np.int8))) + 1
    bounds = np.concatenate([[0], change, [flat.size]])
    runs = np.diff(bounds)
    if flat.size and flat[0]:
        runs = np.concatenate([[0], runs])
    return {"size": [int(m.shape[0]), int(m.shape[1])], "counts": encode_counts(runs)}


def rle_area(rle: dict[str, Any]) -> int:
    """Foreground pixel count of a COCO RLE."""
    cnt, _, _ = _counts(rle)
    return int(cnt[1::2].sum())


def _polygon_runs(xy: np.ndarray, h: int, w: int) -> np.ndarray:
    """Run lengths of one polygon ``(K, 2)`` as the COCO API rasterises it."""
    scale = 5.0
    x = np.trunc(scale * xy[:, 0] + 0.5).astype(np.int64)
    y = np.trunc(scale * xy[:, 1] + 0.5).astype(np.int64)
    x = np.append(x, x[0])
    y = np.append(y, y[0])
    us, vs = [], []
    for j in range(len(xy)):  # one vectorised segment per polygon edge
        xs, xe, ys, ye = x[j], x[j + 1], y[j], y[j + 1]
        dx, dy = abs(xe - xs), abs(ys - ye)
        flip = (dx >= dy and xs > xe) or (dx < dy and ys > ye)
        if flip:
            xs, xe, ys, ye = xe, xs, ye, ys
        if dx >= dy:
            s = (ye - ys) / dx if dx else 0.0
            d = np.arange(dx + 1)
            t = dx - d if flip else d
            us.append(t + xs)
            vs.append(np.trunc(ys + s * t + 0.5).astype(np.int64))
        else:
            s = (xe - xs) / dy
            d = np.arange(dy + 1)
            t = dy - d if flip else d
            vs.append(t + ys)
            us.append(np.trunc(xs + s * t + 0.5).astype(np.int64))
    u = np.concatenate(us)
    v = np.concatenate(vs)
    step = np.flatnonzero(u[1:] != u[:-1]) + 1
    uj, uk = u[step], u[step - 1]
    xd = np.where(uj < uk, uj, uj - 1).astype(np.float64)
    xd = (xd + 0.5) / scale - 0.5
    keep = (np.floor(xd) == xd) & (xd >= 0) & (xd <= w - 1)
    yd = np.minimum(v[step], v[step - 1]).astype(np.float64)
    yd = np.ceil(np.clip((yd + 0.5) / scale - 0.5, 0, h))
    a = np.sort(np.append(xd[keep].astype(np.int64) * h + yd[keep].astype(np.int64), h * w))
    a = np.diff(np.concatenate([[0], a]))
    # zero-length runs (two boundary points in one place) merge their neighbours
    runs: list[int] = [int(a[0])]
    j = 1
    while j < a.size:
        if a[j] > 0:
            runs.append(int(a[j]))
            j += 1
        else:
            j += 1
            if j < a.size:
                runs[-1] += int(a[j])
                j += 1
    return np.asarray(runs, np.int64)


def _polygons_flat(polygons: Sequence[Sequence[float]], h: int, w: int) -> np.ndarray:
    """Column-major flat mask ``(H * W,)`` of the union of flat polygons."""
    flat = np.zeros(h * w, bool)
    for p in polygons:
        xy = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        if len(xy) < 3 or not np.all(np.isfinite(xy)):
            raise InvalidInputError(f"polygon: needs >= 3 finite points, got {len(xy)}")
        flat |= _runs_to_flat(_polygon_runs(xy, h, w))
    return flat


def rle_from_polygons(polygons: Sequence[Sequence[float]], h: int, w: int) -> dict[str, Any]:
    """COCO compressed RLE of the union of ``polygons`` (flat ``[x1, y1, x2, y2, ...]`` px)."""
    return rle_encode(_polygons_flat(polygons, h, w).reshape(w, h).T)


def flat_mask(segmentation: Any, h: int, w: int) -> np.ndarray:
    """A COCO ``segmentation``'s mask flattened column-major ``(H * W,)`` bool.

    COCO's own order; cheaper than :func:`segmentation_mask` where only overlaps are needed.
    An in-memory ``(H, W)`` bool array is taken as it is (no RLE round trip).
    """
    if isinstance(segmentation, np.ndarray):
        if segmentation.shape != (h, w):
            raise InvalidInputError(f"mask: shape {segmentation.shape} on a {h}x{w} image")
        return np.ascontiguousarray(segmentation.astype(bool, copy=False).T).ravel()
    if isinstance(segmentation, list):
        return _polygons_flat(segmentation, h, w)
    if isinstance(segmentation, dict):
        cnt, rh, rw = _counts(segmentation)
        if (rh, rw) != (h, w):
            raise InvalidInputError(f"RLE: size {rh}x{rw} on a {h}x{w} image")
        return _runs_to_flat(cnt) if cnt.size else np.zeros(h * w, bool)
    raise InvalidInputError(f"segmentation: expected polygons or RLE, got {segmentation!r:.60}")


def segmentation_mask(segmentation: Any, h: int, w: int) -> np.ndarray:
    """The ``(H, W)`` bool mask of a COCO ``segmentation`` (polygons, list or string RLE)."""
    return flat_mask(segmentation, h, w).reshape(w, h).T


def polygons_from_mask(mask: np.ndarray, min_points: int = 3) -> list[list[float]]:
    """COCO polygons (``[[x1, y1, x2, y2, ...], ...]``, px) of a mask's outer outlines.

    One polygon per connected part (holes are not representable and are filled), through the
    centres of the boundary pixels (COCO's continuous coordinates: pixel ``(r, c)`` spans
    ``[c, c + 1] x [r, r + 1]``), corners only (collinear points dropped). Lossy: rasterised
    again the region loses about half a pixel along its outline; RLE is exact.
    """
    import cv2

    m = np.ascontiguousarray(np.asarray(mask, dtype=np.uint8))
    if m.ndim != 2:
        raise InvalidInputError(f"mask: expected (H, W), got shape {m.shape}")
    cnts, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = []
    for c in cnts:
        p = c.reshape(-1, 2).astype(np.float64) + 0.5
        if len(p) >= min_points:
            out.append([round(float(v), 2) for v in p.ravel()])
    return out
