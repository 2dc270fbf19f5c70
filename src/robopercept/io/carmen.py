"""CARMEN laser logs (``FLASER``, ``ROBOTLASER1``, ``RAWLASER1``, ``ODOM``; plain or gzip).

One :class:`LaserLog` holds every scan with its stamp (the ``ipc_timestamp``), beam angles,
ranges, the laser pose and the odometry pose written in the scan line, and the ``ODOM``
records. ``RAWLASER1`` scans carry no pose: theirs is interpolated from the ``ODOM`` records.
Max-range readings stay in ``ranges`` (``ranges >= max_range`` means "no return").

Bad lines do not stop a log: a truncated line or a scan whose beam count differs from the log's
first scan is skipped, counted in ``skipped`` and the first ones are named in ``problems``
(file line and reason); a log with no usable scan raises :class:`DatasetFormatError`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError
from robopercept.geometry.angles import wrap_angle
from robopercept.geometry.kinematics import relative_poses
from robopercept.io.csvtable import read_text

__all__ = ["LaserLog", "beam_angles", "match_scans", "read_carmen", "write_carmen"]

#: most problems named in :attr:`LaserLog.problems` (the rest are only counted)
MAX_PROBLEMS = 20
#: most beams a scan may have
MAX_BEAMS = 100_000


def beam_angles(n: int, start: float = -np.pi / 2, fov: float | None = None) -> np.ndarray:
    """Beam angles (rad, laser frame, counter-clockwise) of an ``n``-beam CARMEN scan.

    Without ``fov``: the SICK convention of FLASER lines — an odd ``n`` (181, 361) spans
    -90..+90 deg inclusive, an even ``n`` (180, 360) steps ``pi / n`` from -90 deg.
    """
    if n <= 1:  # fuzzing: a 1-beam FLASER divided by zero here
        return np.full(max(n, 0), 0.0 if fov is None else start)
    if fov is None:
        step = np.pi / (n - 1) if n % 2 == 1 else np.pi / n
    else:
        step = fov / (n - 1) if n > 1 else 0.0
    return start + step * np.arange(n)


@dataclass
class LaserLog:
    """A CARMEN log.

    Attributes
    ----------
    stamps : (N,) float
        s, each scan's ``ipc_timestamp`` (file order; not necessarily monotonic).
    angles : (B,) float
        Beam angles in rad.
    ranges : (N, B) float32
        m; ``>= max_range`` is no return.
    laser_poses, odom_poses : (N, 3) float
        The two pose triples of each scan line (x, y in m, theta in rad).
    odom : (M, 4) float
        ``ODOM`` records: t, x, y, theta (file order).
    max_range : float
        The log's no-return value (the largest reading, or the ``ROBOTLASER1`` field).
    """

    path: Path
    stamps: np.ndarray
    angles: np.ndarray
    ranges: np.ndarray
    laser_poses: np.ndarray
    odom_poses: np.ndarray
    odom: np.ndarray
    max_range: float
    params: dict[str, str] = field(default_factory=dict)
    skipped: int = 0
    problems: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    def subset(self, index: slice | np.ndarray) -> LaserLog:
        """The scans at ``index`` (file order kept; ODOM records within their time span)."""
        t = self.stamps[index]
        keep = (self.odom[:, 0] >= t.min()) & (self.odom[:, 0] <= t.max()) if t.size else []
        return LaserLog(
            self.path,
            t,
            self.angles,
            self.ranges[index],
            self.laser_poses[index],
            self.odom_poses[index],
            self.odom[keep],
            self.max_range,
            dict(self.params),
        )

    def odometry_increments(self) -> np.ndarray:
        """(N - 1, 3) odometry motion between consecutive scans, in the earlier scan's frame."""
        return relative_poses(self.odom_poses[:-1], self.odom_poses[1:])


def read_carmen(path: str | os.PathLike[str]) -> LaserLog:
    """Read a CARMEN log (``.log``, ``.clf``, optionally gzip-compressed)."""
    p = Path(path)
    lines = read_text(p).splitlines()
    stamps: list[float] = []
    ranges: list[np.ndarray] = []
    lposes: list[np.ndarray] = []
    oposes: list[np.ndarray | None] = []
    odom: list[tuple[float, float, float, float]] = []
    params: dict[str, str] = {}
    problems: list[str] = []
    skipped = 0
    n_beams: int | None = None
    geometry: tuple[float, float | None] = (-np.pi / 2, None)
    max_range = 0.0

    def skip(n: int, why: str) -> None:
        nonlocal skipped
        skipped += 1
        if len(problems) < MAX_PROBLEMS:
            problems.append(f"{p}:{n}: {why}")

    for n, line in enumerate(lines, 1):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        kind = f[0]
        try:
            if kind == "ODOM":
                if len(f) < 8:
                    skip(n, f"ODOM line has {len(f)} fields, expected >= 8 (truncated?)")
                    continue
                rec = (float(f[7]), float(f[1]), float(f[2]), float(f[3]))
                if not all(np.isfinite(rec)):
                    skip(n, "ODOM with NaN/Inf")
                    continue
                odom.append(rec)
            elif kind == "PARAM" and len(f) >= 3:
                params[f[1]] = f[2]
            elif kind in ("FLASER", "RLASER"):
                if kind == "RLASER":
                    continue  # rear laser: not used
                nb = int(f[1])
                if not 0 < nb <= MAX_BEAMS:
                    skip(n, f"FLASER with {nb} beams")
                    continue
                if len(f) < 2 + nb + 7:
                    skip(
                        n,
                        f"FLASER line has {len(f)} fields, {nb} beams need {2 + nb + 7} (truncated?)",
                    )
                    continue
                if n_beams is None:
                    n_beams = nb
                elif nb != n_beams:
                    skip(n, f"scan with {nb} beams in a log of {n_beams}-beam scans")
                    continue
                vals = np.asarray(f[2 : 9 + nb], dtype=float)
                ranges.append(vals[:nb])
                lposes.append(vals[nb : nb + 3])
                oposes.append(vals[nb + 3 : nb + 6])
                stamps.append(float(vals[nb + 6]))
            elif kind in ("ROBOTLASER1", "RAWLASER1"):
                nb = int(f[8])
                if not 0 < nb <= MAX_BEAMS:
                    skip(n, f"{kind} with {nb} beams")
                    continue
                nrem_at = 9 + nb
                if len(f) <= nrem_at:
                    skip(n, f"{kind} line truncated")
                    continue
                nrem = int(f[nrem_at])
                if not 0 <= nrem <= MAX_BEAMS:  # fuzzing: a negative count sliced backwards
                    skip(n, f"{kind} with {nrem} remission values")
                    continue
                rest = nrem_at + 1 + nrem
                need = rest + (14 if kind == "ROBOTLASER1" else 3)
                if len(f) < need:
                    skip(n, f"{kind} line has {len(f)} fields, expected {need} (truncated?)")
                    continue
                if n_beams is None:
                    n_beams = nb
                    geometry = (float(f[2]), float(f[3]))
                    max_range = float(f[5])
                elif nb != n_beams:
                    skip(n, f"scan with {nb} beams in a log of {n_beams}-beam scans")
                    continue
                rr = np.asarray(f[9 : 9 + nb], dtype=float)
                if kind == "ROBOTLASER1":
                    lp_ = np.asarray(f[rest : rest + 3], dtype=float)
                    op_ = np.asarray(f[rest + 3 : rest + 6], dtype=float)
                    st_ = float(f[rest + 11])
                    ranges.append(rr)
                    lposes.append(lp_)
                    oposes.append(op_)
                    stamps.append(st_)
                else:
                    st_ = float(f[rest])
                    ranges.append(rr)
                    lposes.append(np.full(3, np.nan))
                    oposes.append(None)
                    stamps.append(st_)
        except (ValueError, IndexError) as e:
            skip(n, f"{kind} line does not parse ({e})")
    if not stamps:
        raise DatasetFormatError(
            f"no laser scans (FLASER/ROBOTLASER1/RAWLASER1) ({skipped} lines skipped)", p
        )
    try:
        r = np.asarray(ranges, dtype=np.float32)
        lp = np.asarray(lposes, dtype=float)
    except ValueError as e:
        raise DatasetFormatError(f"a scan has a non-number range or pose ({e})", p) from None
    t = np.asarray(stamps, dtype=float)
    od = np.asarray(odom, dtype=float).reshape(-1, 4)
    op = np.empty_like(lp)
    has = np.array([o is not None for o in oposes])
    if has.any():
        op[has] = np.asarray([o for o in oposes if o is not None], dtype=float)
    if (~has).any():
        if od.shape[0] < 2:
            raise DatasetFormatError("RAWLASER1 scans need ODOM records for their poses", p)
        order = np.argsort(od[:, 0], kind="stable")
        o = od[order]
        th = np.unwrap(o[:, 3])
        op[~has] = np.column_stack(
            [
                np.interp(t[~has], o[:, 0], o[:, 1]),
                np.interp(t[~has], o[:, 0], o[:, 2]),
                wrap_angle(np.interp(t[~has], o[:, 0], th)),
            ]
        )
        lp[~has] = op[~has]
    bad = ~(np.isfinite(t) & np.all(np.isfinite(lp), axis=1) & np.all(np.isfinite(op), axis=1))
    bad |= ~np.all(np.isfinite(r), axis=1) | np.any(r < 0, axis=1)
    if bad.any():
        for i in np.flatnonzero(bad)[: max(0, MAX_PROBLEMS - len(problems))]:
            problems.append(f"{p}: scan {int(i)} has NaN/Inf/negative values")
        skipped += int(bad.sum())
        t, r, lp, op = t[~bad], r[~bad], lp[~bad], op[~bad]
        if t.size == 0:
            raise DatasetFormatError("no finite laser scans", p)
    assert n_beams is not None
    if geometry[1] is None:
        angles = beam_angles(n_beams)
        max_range = float(r.max())
    else:
        angles = beam_angles(n_beams, geometry[0], geometry[1])
    return LaserLog(p, t, angles, r, lp, op, od, max_range, params, skipped, problems)


def match_scans(a: LaserLog, b: LaserLog) -> np.ndarray:
    """For each scan of ``a``, the index of the scan of ``b`` with identical ranges (-1: none).

    Scans are matched in order (``a`` a subsequence of ``b``, e.g. a corrected log of its raw
    log, whose time bases differ).
    """
    if a.ranges.shape[1] != b.ranges.shape[1]:
        return np.full(len(a), -1)
    index: dict[bytes, list[int]] = {}
    for j, row in enumerate(b.ranges):
        index.setdefault(row.tobytes(), []).append(j)
    out = np.full(len(a), -1)
    last = -1
    for i, row in enumerate(a.ranges):
        cands = index.get(row.tobytes(), [])
        k = next((j for j in cands if j > last), -1)
        if k >= 0:
            out[i] = last = k
    return out


def write_carmen(
    path: str | os.PathLike[str], log: LaserLog, poses: np.ndarray | None = None
) -> Path:
    """Write ``log`` as FLASER lines (atomically).

    ``poses`` (N, 3), if given, replace both pose triples of each scan (e.g. a SLAM result).
    """
    from robopercept.core.atomic import atomic_open

    pz = log.laser_poses if poses is None else np.asarray(poses, float)
    with atomic_open(path) as fh:
        fh.write("# written by robopercept\n")
        t0 = float(log.stamps[0])
        for i in range(len(log)):
            rr = " ".join(f"{v:.2f}" for v in log.ranges[i])
            x, y, th = pz[i]
            fh.write(
                f"FLASER {log.ranges.shape[1]} {rr} {x:.6f} {y:.6f} {th:.6f} {x:.6f} {y:.6f} "
                f"{th:.6f} {log.stamps[i]:.6f} robopercept {log.stamps[i] - t0:.6f}\n"
            )
    return Path(path)
