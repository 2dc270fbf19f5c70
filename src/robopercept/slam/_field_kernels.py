"""Compiled bilinear look-up of a likelihood field (``robopercept[fast]``).

:meth:`robopercept.slam.scan_matching.LikelihoodField.bilinear` evaluates the field and its
gradient at every (particle, beam) point; numpy needs ~25 full-size temporaries for it (63 ms
for the 60,000-particle climb of global MCL), this loop one pass. Same formula, float64, same
clipping at the border: results equal to round-off (tested). Compiled by
:func:`robopercept.core.jit.compiled` on first use.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["bilinear"]


def bilinear(
    pad: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    xy: np.ndarray,
    val: np.ndarray,
    grad: np.ndarray,
) -> None:
    """Field values and gradients at points, written into ``val`` and ``grad``.

    ``val (N,)`` and ``grad (N, 2)`` (per m) at ``xy (N, 2)`` of the padded field
    ``pad (rows + 2, cols + 2)`` with origin ``(ox, oy)`` and cell size ``res`` (m).
    """
    rows, cols = pad.shape[0] - 2, pad.shape[1] - 2
    for n in range(xy.shape[0]):
        gx = (xy[n, 0] - ox) / res - 0.5
        gy = (xy[n, 1] - oy) / res - 0.5
        j0, i0 = math.floor(gx), math.floor(gy)
        fx, fy = gx - j0, gy - i0
        i = min(max(i0 + 1, 0), rows)
        j = min(max(j0 + 1, 0), cols)
        v00, v01 = float(pad[i, j]), float(pad[i, j + 1])
        v10, v11 = float(pad[i + 1, j]), float(pad[i + 1, j + 1])
        val[n] = (1 - fy) * ((1 - fx) * v00 + fx * v01) + fy * ((1 - fx) * v10 + fx * v11)
        grad[n, 0] = ((1 - fy) * (v01 - v00) + fy * (v11 - v10)) / res
        grad[n, 1] = ((1 - fx) * (v10 - v00) + fx * (v11 - v01)) / res
