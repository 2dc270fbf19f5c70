"""SLAM-benchmark relation files (Kümmerle et al. 2009): ``t1 t2 x y z roll pitch yaw``.

Each line is the pose of the robot at the scan stamped ``t2`` in the frame of the scan stamped
``t1`` (m, rad; z, roll and pitch are 0 for 2-D logs).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError
from robopercept.io.csvtable import read_text

__all__ = ["Relations", "read_relations"]


@dataclass(frozen=True)
class Relations:
    """Relations: ``t1``, ``t2`` (N,) s and ``rel`` (N, 3) = x, y (m), yaw (rad)."""

    path: Path | None
    t1: np.ndarray
    t2: np.ndarray
    rel: np.ndarray

    def __len__(self) -> int:
        return int(self.t1.shape[0])


def read_relations(path: str | os.PathLike[str]) -> Relations:
    """Read a ``.relations`` file; a malformed line raises with file and line."""
    p = Path(path)
    rows = []
    for n, line in enumerate(read_text(p).splitlines(), 1):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        if len(f) != 8:
            raise DatasetFormatError(
                f"a relation has 8 fields (t1 t2 x y z roll pitch yaw), got {len(f)}", p, n
            )
        try:
            v = [float(x) for x in f]
        except ValueError:
            raise DatasetFormatError(f"non-number in relation {line!r}", p, n) from None
        if not all(np.isfinite(v)):
            raise DatasetFormatError(f"NaN/Inf in relation {line!r}", p, n)
        rows.append(v)
    if not rows:
        raise DatasetFormatError("no relations", p)
    a = np.asarray(rows)
    return Relations(p, a[:, 0], a[:, 1], a[:, [2, 3, 7]])
