"""Map against reference map.

Occupied-cell precision/recall with a cell tolerance and the correlation of occupancy (or
reflection) probabilities, over the cells both maps observed.

Cell-wise agreement is not used as the headline: in a room most observed cells are free, so a
map that shows no walls at all still "agrees" on ~90 % of cells. Precision/recall on the
occupied cells and the probability correlation fail such a map.
"""

from __future__ import annotations

import numpy as np

from robopercept.core.errors import ShapeError
from robopercept.types import GridMap

__all__ = ["compare_maps"]


def _observed(g: GridMap, min_count: float) -> np.ndarray:
    if g.hits is not None and g.misses is not None:
        return (g.hits + g.misses) >= min_count
    return np.abs(g.log_odds) > 1e-9  # type: ignore[arg-type]


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    if r <= 0:
        return mask
    import cv2

    k = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool)


def compare_maps(
    predicted: GridMap,
    reference: GridMap,
    *,
    threshold: float = 0.5,
    tolerance: int = 1,
    min_count: float = 1.0,
) -> dict[str, float]:
    """Compare two maps of one grid geometry.

    Parameters
    ----------
    predicted, reference : GridMap
        Same shape; reflection maps (hits/misses) or occupancy maps (log-odds).
    threshold : float
        Probability at or above which a cell is occupied.
    tolerance : int
        A predicted occupied cell is correct when a reference occupied cell lies within this
        many cells (Chebyshev distance), and vice versa for recall.
    min_count : float
        Expected beam count (hits + misses) a reflection-map cell needs to count as observed.

    Returns
    -------
    dict
        ``occupied_precision``, ``occupied_recall``, ``occupied_f1`` (precision NaN when the
        predicted map has no occupied cell, recall NaN when the reference has none; F1 is then
        0, or NaN when neither has any), ``probability_correlation`` (Pearson, over cells both observed),
        ``cell_agreement`` (the lenient cell-wise agreement, for reference) and ``cells``.
    """
    if predicted.shape != reference.shape:
        raise ShapeError(
            f"maps: expected one grid geometry, got {predicted.shape} and {reference.shape}"
        )
    seen = _observed(predicted, min_count) & _observed(reference, min_count)
    pp, pr = predicted.probability(), reference.probability()
    occ_p = (pp >= threshold) & seen
    occ_r = (pr >= threshold) & seen
    nan = float("nan")
    prec = float(np.mean(_dilate(occ_r, tolerance)[occ_p])) if occ_p.any() else nan
    rec = float(np.mean(_dilate(occ_p, tolerance)[occ_r])) if occ_r.any() else nan
    if not (occ_p.any() and occ_r.any()):  # walls in one map only: 0; in neither: undefined
        f1 = 0.0 if (occ_p.any() or occ_r.any()) else nan
    else:
        f1 = 2 * prec * rec / (prec + rec) if prec + rec > 0 else 0.0
    a, b = pp[seen], pr[seen]
    corr = float(np.corrcoef(a, b)[0, 1]) if len(a) > 2 and a.std() > 0 and b.std() > 0 else nan
    agree = float(np.mean((a >= threshold) == (b >= threshold))) if len(a) else nan
    return {
        "occupied_precision": prec,
        "occupied_recall": rec,
        "occupied_f1": float(f1),
        "probability_correlation": corr,
        "cell_agreement": agree,
        "cells": float(seen.sum()),
    }
