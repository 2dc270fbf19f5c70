"""COCO detection and instance-segmentation metrics, equal to ``pycocotools``' COCOeval.

:func:`evaluate_coco` takes a COCO instances file (or its dict) and a results list (``image_id``,
``category_id``, ``score`` and ``bbox`` or ``segmentation``) and returns the twelve standard
numbers (AP at IoU 0.50:0.95, AP50, AP75, AP small/medium/large, AR at 1/10/100 detections,
AR small/medium/large) with the full precision array for PR curves. The rules are COCOeval's:
101 recall points, greedy matching by score at each IoU threshold, crowd regions and
out-of-range areas ignored, IoU against a crowd region = intersection / detection area.
Masks are rasterised with COCO's own polygon rule (:mod:`robopercept.io.labels.rle`), so no
``pycocotools`` is needed; on the test fixtures every number and the whole precision array are
equal to it (difference 0.0). COCOeval's quirks are kept so numbers compare: a mask result's
area (for small / medium / large) is its box's area when the first result carries a box.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.io.labels.coco import read_coco_json as load_coco_json
from robopercept.io.labels.rle import flat_mask, rle_area

__all__ = ["AREA_RANGES", "STAT_NAMES", "CocoEvaluation", "evaluate_coco", "load_coco_json"]

#: the twelve summary numbers, in COCOeval's ``stats`` order
STAT_NAMES = (
    "AP",
    "AP50",
    "AP75",
    "APs",
    "APm",
    "APl",
    "AR1",
    "AR10",
    "AR100",
    "ARs",
    "ARm",
    "ARl",
)
#: area ranges (px^2) all, small, medium, large
AREA_RANGES = ((0.0, 1e10), (0.0, 32.0**2), (32.0**2, 96.0**2), (96.0**2, 1e10))
IOU_THRESHOLDS = np.linspace(0.5, 0.95, 10)
RECALL_POINTS = np.linspace(0.0, 1.0, 101)


@dataclass(frozen=True)
class CocoEvaluation:
    """COCO metrics of one evaluation.

    Attributes
    ----------
    stats : dict
        :data:`STAT_NAMES` -> value (-1 where no ground truth defines it, as COCOeval).
    precision : ndarray
        ``(T, R, K, A, M)`` interpolated precision at IoU threshold t, recall point r,
        category k, area range a and detection cap m; -1 where undefined.
    recall : ndarray
        ``(T, K, A, M)`` recall at all detections; -1 where undefined.
    category_ids : tuple of int
        The categories along K.
    max_dets : tuple of int
        The detection caps along M.
    iou_type : str
        ``"bbox"`` or ``"segm"``.
    """

    stats: dict[str, float]
    precision: np.ndarray
    recall: np.ndarray
    category_ids: tuple[int, ...]
    max_dets: tuple[int, ...]
    iou_type: str

    def pr_curve(self, iou: float = 0.5, category_id: int | None = None) -> np.ndarray:
        """Precision at the 101 recall points ``(101,)``.

        Mean over categories (or of ``category_id``), area all, the largest detection cap;
        NaN where undefined.
        """
        t = int(np.argmin(np.abs(IOU_THRESHOLDS - iou)))
        p = self.precision[t, :, :, 0, -1]
        if category_id is not None:
            p = p[:, [self.category_ids.index(category_id)]]
        p = np.where(p > -1, p, np.nan)
        with np.errstate(all="ignore"):
            ok = np.any(np.isfinite(p), axis=1)
            return np.where(ok, np.nanmean(np.where(ok[:, None], p, 0.0), axis=1), np.nan)


def _load_results(
    results: str | os.PathLike[str] | Sequence[dict[str, Any]], gt: dict[str, Any], iou_type: str
) -> list[dict[str, Any]]:
    where = None
    if isinstance(results, str | os.PathLike):
        where = Path(results)
        try:
            results = json.loads(where.read_text("utf-8-sig"))
        except (OSError, ValueError) as exc:
            raise DatasetFormatError(f"not a COCO results file ({exc})", where) from None
    if not isinstance(results, Sequence):
        raise DatasetFormatError("COCO results: expected a list of detections", where)
    ims = {int(im["id"]) for im in gt["images"]}
    # COCOeval's loadRes: when the first result has a box, every mask result's area (for the
    # area ranges) is its box's area; otherwise the mask's
    box_area = bool(results) and isinstance(results[0], dict) and bool(results[0].get("bbox"))
    out = []
    for k, r in enumerate(results):
        try:
            d = {
                "image_id": int(r["image_id"]),
                "category_id": int(r["category_id"]),
                "score": float(r["score"]),
            }
            if iou_type == "bbox":
                d["bbox"] = [float(v) for v in r["bbox"]]
                if len(d["bbox"]) != 4:
                    raise ValueError
            else:
                d["segmentation"] = r["segmentation"]
                if box_area and r.get("bbox"):
                    d["bbox"] = [float(v) for v in r["bbox"]]
        except (KeyError, ValueError, TypeError):
            need = "bbox" if iou_type == "bbox" else "segmentation"
            raise DatasetFormatError(
                f"result {k}: needs image_id, category_id, score and {need}", where
            ) from None
        if d["image_id"] not in ims:
            raise DatasetFormatError(
                f"result {k}: image_id {d['image_id']} is not in the ground truth", where
            )
        if not np.isfinite(d["score"]):
            raise DatasetFormatError(f"result {k}: score {d['score']} is not finite", where)
        out.append(d)
    return out


def _box_iou_coco(dt: np.ndarray, gt: np.ndarray, crowd: np.ndarray) -> np.ndarray:
    """IoU of xywh boxes ``(D, 4)`` x ``(G, 4)``; intersection / dt area against crowds."""
    dx2, dy2 = dt[:, 0] + dt[:, 2], dt[:, 1] + dt[:, 3]
    gx2, gy2 = gt[:, 0] + gt[:, 2], gt[:, 1] + gt[:, 3]
    iw = np.minimum(dx2[:, None], gx2[None]) - np.maximum(dt[:, None, 0], gt[None, :, 0])
    ih = np.minimum(dy2[:, None], gy2[None]) - np.maximum(dt[:, None, 1], gt[None, :, 1])
    inter = np.where((iw > 0) & (ih > 0), iw * ih, 0.0)
    da = (dt[:, 2] * dt[:, 3])[:, None]
    union = np.where(crowd[None], da, da + (gt[:, 2] * gt[:, 3])[None] - inter)
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def _mask_iou_coco(dt: np.ndarray, gt: np.ndarray, crowd: np.ndarray) -> np.ndarray:
    """IoU of flat bool masks ``(D, P)`` x ``(G, P)`` by packed bit counts."""
    d = np.packbits(dt, axis=1)
    g = np.packbits(gt, axis=1)
    da = dt.sum(1).astype(np.float64)
    ga = gt.sum(1).astype(np.float64)
    inter = np.empty((len(d), len(g)))
    for i in range(len(d)):  # one row of bit counts at a time bounds the memory
        inter[i] = np.bitwise_count(d[i][None] & g).sum(1)
    union = np.where(crowd[None], da[:, None], da[:, None] + ga[None] - inter)
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def _match(
    ious: np.ndarray, gt_ignore: np.ndarray, crowd: np.ndarray, thresholds: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """COCOeval's greedy matching at every threshold at once.

    ``ious (D, G)`` has detections by descending score and the ignored ground truth last.
    Returns the matched gt index ``(T, D)`` (-1 none) and whether it is ignored ``(T, D)``.
    """
    t_n, (d_n, g_n) = len(thresholds), ious.shape
    dtm = np.full((t_n, d_n), -1, np.int64)
    dt_ig = np.zeros((t_n, d_n), bool)
    if d_n == 0 or g_n == 0:
        return dtm, dt_ig
    taken = np.zeros((t_n, g_n), bool)
    thr = np.minimum(thresholds, 1 - 1e-10)[:, None]
    idx = np.arange(g_n)
    for d in range(d_n):
        ok = (~taken | crowd[None]) & (ious[d][None] >= thr)  # (T, G)
        for group in (~gt_ignore, gt_ignore):  # a non-ignored match ends the search
            cand = ok & group[None] & (dtm[:, d] < 0)[:, None]
            v = np.where(cand, ious[d][None], -1.0)
            best = v.max(axis=1)
            # ties go to the last ground truth, as COCOeval's ">= best" scan
            j = g_n - 1 - np.argmax((v == best[:, None])[:, ::-1] & cand[:, ::-1], axis=1)
            hit = best >= 0
            dtm[hit, d] = idx[j[hit]]
        rows = np.flatnonzero(dtm[:, d] >= 0)
        taken[rows, dtm[rows, d]] = True
        dt_ig[rows, d] = gt_ignore[dtm[rows, d]]
    return dtm, dt_ig


def evaluate_coco(
    ground_truth: str | os.PathLike[str] | dict[str, Any],
    results: str | os.PathLike[str] | Sequence[dict[str, Any]],
    iou_type: str = "bbox",
    *,
    image_ids: Sequence[int] | None = None,
    category_ids: Sequence[int] | None = None,
    max_dets: Sequence[int] = (1, 10, 100),
    use_categories: bool = True,
) -> CocoEvaluation:
    """COCO AP / AR of ``results`` against ``ground_truth``.

    Parameters
    ----------
    ground_truth : path or dict
        A COCO instances file (``images``, ``annotations``, ``categories``).
    results : path or list of dict
        Detections: ``image_id``, ``category_id``, ``score`` and ``bbox`` (x, y, w, h px) or
        ``segmentation`` (RLE or polygons; in memory also an ``(H, W)`` bool mask).
    iou_type : {"bbox", "segm"}
        Box or mask IoU.
    image_ids, category_ids : sequence of int, optional
        Evaluate on these only (default: every image and category of the ground truth).
    max_dets : sequence of int
        Detection caps per image (the last is used for AP).
    use_categories : bool
        False pools all categories (class-agnostic), as COCOeval's ``useCats = 0``.

    Returns
    -------
    CocoEvaluation
        The twelve numbers and the precision / recall arrays.
    """
    if iou_type not in ("bbox", "segm"):
        raise InvalidInputError(f"iou_type: expected 'bbox' or 'segm', got {iou_type!r}")
    gt = load_coco_json(ground_truth)
    dts = _load_results(results, gt, iou_type)
    md = tuple(int(m) for m in max_dets)
    if not md or min(md) < 1:
        raise InvalidInputError(f"max_dets: expected positive ints, got {max_dets!r}")
    all_ids = (int(i["id"]) for i in gt["images"])
    img_ids = sorted(set(all_ids if image_ids is None else (int(i) for i in image_ids)))
    cat_ids = sorted(int(c["id"]) for c in gt["categories"])
    if category_ids is not None:
        cat_ids = sorted(int(c) for c in category_ids)
    sizes = {int(i["id"]): (int(i.get("height", 0)), int(i.get("width", 0))) for i in gt["images"]}
    keys = cat_ids if use_categories else [-1]
    sel_img, sel_cat = set(img_ids), set(cat_ids)

    gts: dict[tuple[int, int], list[dict]] = defaultdict(list)
    for a in gt["annotations"]:
        if int(a["image_id"]) in sel_img and int(a["category_id"]) in sel_cat:
            gts[int(a["image_id"]), int(a["category_id"]) if use_categories else -1].append(a)
    dt_by: dict[tuple[int, int], list[dict]] = defaultdict(list)
    for d in dts:
        if d["image_id"] in sel_img and d["category_id"] in sel_cat:
            dt_by[d["image_id"], d["category_id"] if use_categories else -1].append(d)

    t_n, r_n, k_n, a_n, m_n = len(IOU_THRESHOLDS), len(RECALL_POINTS), len(keys), 4, len(md)
    # per (category, area): lists over images of (scores, dtm (T,D), dt_ig (T,D), n_gt)
    evals: list[list[list[tuple]]] = [[[] for _ in range(a_n)] for _ in range(k_n)]
    for ki, c in enumerate(keys):
        for iid in img_ids:
            g, d = gts.get((iid, c), []), dt_by.get((iid, c), [])
            if not g and not d:
                continue
            d = sorted(d, key=lambda r: -r["score"])[: md[-1]]  # stable, as mergesort
            crowd0 = np.array([bool(x.get("iscrowd", 0)) for x in g], bool)
            ious0, d_area = _ious(g, d, crowd0, iou_type, sizes.get(iid, (0, 0)), iid)
            g_area = np.array([float(x.get("area", 0.0)) for x in g])
            scores = np.array([x["score"] for x in d])
            for ai, (lo, hi) in enumerate(AREA_RANGES):
                g_ig = crowd0 | (g_area < lo) | (g_area > hi)
                order = np.argsort(g_ig, kind="stable")
                dtm, dt_ig = _match(ious0[:, order], g_ig[order], crowd0[order], IOU_THRESHOLDS)
                out = (d_area < lo) | (d_area > hi)
                dt_ig |= (dtm < 0) & out[None]
                evals[ki][ai].append((scores, dtm >= 0, dt_ig, int(np.sum(~g_ig))))

    precision = -np.ones((t_n, r_n, k_n, a_n, m_n))
    recall = -np.ones((t_n, k_n, a_n, m_n))
    for ki in range(k_n):
        for ai in range(a_n):
            e = evals[ki][ai]
            if not e:
                continue
            npig = sum(x[3] for x in e)
            if npig == 0:
                continue
            for mi, m in enumerate(md):
                s = np.concatenate([x[0][:m] for x in e])
                inds = np.argsort(-s, kind="mergesort")
                tpm = np.concatenate([x[1][:, :m] for x in e], axis=1)[:, inds]
                ign = np.concatenate([x[2][:, :m] for x in e], axis=1)[:, inds]
                tp = np.cumsum(tpm & ~ign, axis=1).astype(np.float64)
                fp = np.cumsum(~tpm & ~ign, axis=1).astype(np.float64)
                nd = tp.shape[1]
                if nd == 0:
                    recall[:, ki, ai, mi] = 0.0
                    precision[:, :, ki, ai, mi] = 0.0
                    continue
                rc = tp / npig
                pr = tp / (fp + tp + np.spacing(1))
                recall[:, ki, ai, mi] = rc[:, -1]
                pr = np.maximum.accumulate(pr[:, ::-1], axis=1)[:, ::-1]
                for ti in range(t_n):
                    pos = np.searchsorted(rc[ti], RECALL_POINTS, side="left")
                    q = np.zeros(r_n)
                    ok = pos < nd
                    q[ok] = pr[ti, pos[ok]]
                    precision[ti, :, ki, ai, mi] = q
    stats = _summarize(precision, recall, md)
    return CocoEvaluation(stats, precision, recall, tuple(keys), md, iou_type)


def _ious(
    g: list[dict], d: list[dict], crowd: np.ndarray, iou_type: str, hw: tuple[int, int], iid: int
) -> tuple[np.ndarray, np.ndarray]:
    """IoU ``(D, G)`` and detection areas ``(D,)`` of one image and category."""
    if iou_type == "bbox":
        db = np.array([x["bbox"] for x in d], np.float64).reshape(-1, 4)
        gb = np.array([x["bbox"] for x in g], np.float64).reshape(-1, 4)
        ious = _box_iou_coco(db, gb, crowd) if len(d) and len(g) else np.zeros((len(d), len(g)))
        return ious, db[:, 2] * db[:, 3]
    h, w = hw
    if h <= 0 or w <= 0:
        raise DatasetFormatError(f"image {iid}: mask evaluation needs its width and height")
    dm = np.stack([_mask(x["segmentation"], h, w, iid) for x in d]) if d else None
    gm = np.stack([_mask(x.get("segmentation", []), h, w, iid) for x in g]) if g else None
    d_area = np.array([_result_area(x, m) for x, m in zip(d, dm, strict=True)] if d else [])
    if dm is None or gm is None:
        return np.zeros((len(d), len(g))), d_area
    return _mask_iou_coco(dm, gm, crowd), d_area


def _result_area(r: dict[str, Any], mask: np.ndarray) -> float:
    """A segmentation result's area as COCOeval's loadRes: its box's when it has one."""
    if "bbox" in r:
        return float(r["bbox"][2] * r["bbox"][3])
    seg = r["segmentation"]
    return float(rle_area(seg)) if isinstance(seg, dict) else float(mask.sum())


def _mask(seg: Any, h: int, w: int, iid: int) -> np.ndarray:
    try:
        return flat_mask(seg, h, w)
    except InvalidInputError as exc:
        raise DatasetFormatError(f"image {iid}: {exc}") from None


def _summarize(precision: np.ndarray, recall: np.ndarray, md: tuple[int, ...]) -> dict[str, float]:
    def mean(x: np.ndarray) -> float:
        v = x[x > -1]
        return float(np.mean(v)) if v.size else -1.0

    def cap(m: int) -> int:
        return md.index(m) if m in md else len(md) - 1

    last = len(md) - 1
    ap = [
        mean(precision[:, :, :, 0, last]),
        mean(precision[0, :, :, 0, last]),
        mean(precision[5, :, :, 0, last]),
        mean(precision[:, :, :, 1, last]),
        mean(precision[:, :, :, 2, last]),
        mean(precision[:, :, :, 3, last]),
    ]
    ar = [
        mean(recall[:, :, 0, cap(1)]),
        mean(recall[:, :, 0, cap(10)]),
        mean(recall[:, :, 0, last]),
        mean(recall[:, :, 1, last]),
        mean(recall[:, :, 2, last]),
        mean(recall[:, :, 3, last]),
    ]
    return dict(zip(STAT_NAMES, ap + ar, strict=True))
