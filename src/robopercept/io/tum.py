"""TUM trajectory files: one pose per line, ``t x y z qx qy qz qw``; ``#`` starts a comment."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_text
from robopercept.core.errors import DatasetFormatError
from robopercept.geometry import SO3
from robopercept.io.csvtable import read_text
from robopercept.types import Trajectory

__all__ = ["read_tum", "se2_to_tum", "write_tum"]


def se2_to_tum(poses: np.ndarray) -> np.ndarray:
    """``(T, 3)`` planar poses -> ``(T, 7)`` TUM rows (z = 0, rotation about z)."""
    p = np.asarray(poses, dtype=np.float64)
    half = p[:, 2] / 2
    return np.column_stack(
        [
            p[:, 0],
            p[:, 1],
            np.zeros(len(p)),
            np.zeros(len(p)),
            np.zeros(len(p)),
            np.sin(half),
            np.cos(half),
        ]
    )


def write_tum(path: str | os.PathLike[str], traj: Trajectory) -> Path:
    """Write a trajectory (SE2 rows are lifted to 3-D) atomically, 9 significant decimals."""
    rows = se2_to_tum(traj.poses) if traj.is_se2 else traj.poses
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    lines += [
        f"{t:.9f} " + " ".join(f"{v:.9f}" for v in r) for t, r in zip(traj.stamp, rows, strict=True)
    ]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def read_tum(
    path: str | os.PathLike[str], planar: bool = False, repeated_stamps: bool = False
) -> Trajectory:
    """Read a TUM file; with ``planar`` return ``x y yaw`` rows. Errors name the file and line.

    Stamps must increase; with ``repeated_stamps`` equal ones are kept (a :class:`Trajectory`
    allows them: an estimate on a log whose odometry repeats a time, MRCLAM's, has them).
    """
    p = Path(path)
    text = read_text(p)
    stamps, rows = [], []
    for n, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise DatasetFormatError(
                f"expected 8 numbers (t x y z qx qy qz qw), got {len(parts)}", p, n
            )
        try:
            vals = [float(v) for v in parts]
        except ValueError:
            raise DatasetFormatError(f"not a number in {s!r}", p, n) from None
        if not np.all(np.isfinite(vals)):
            raise DatasetFormatError(f"non-finite value in {s!r}", p, n)
        if stamps and (vals[0] < stamps[-1] or (vals[0] == stamps[-1] and not repeated_stamps)):
            # reliability D29: a duplicated line
            raise DatasetFormatError(
                f"timestamps must increase: {vals[0]!r} after {stamps[-1]!r}", p, n
            )
        if not np.any(vals[4:]):  # a zero quaternion is no rotation
            raise DatasetFormatError(f"zero quaternion in {s!r}", p, n)
        stamps.append(vals[0])
        rows.append(vals[1:])
    arr = np.array(rows).reshape(-1, 7)
    if planar:
        yaw = np.array([SO3.from_quat(r[3:]).as_rpy()[2] for r in arr])
        return Trajectory(
            np.array(stamps), np.column_stack([arr[:, 0], arr[:, 1], yaw]).reshape(-1, 3)
        )
    return Trajectory(np.array(stamps), arr)
