"""Victoria Park (ACFR) loader: the pre-extracted tree sightings + odometry text file, with GPS.

``victoria_park.txt`` (the GTSAM/iSAM form) has relative-pose odometry and tree sightings in the
vehicle frame but no timestamps. When the raw dead reckoning ``aa3_dr.mat`` is beside it, each
pose gets a time by matching the distance travelled (both come from the same wheel encoder:
4026.60 m in the text file against 4026.64 m from ``aa3_dr`` with the Guivant-Nebot rear-axle
correction), which lets the GPS fixes of ``aa3_gpsx.mat`` be compared with the estimate.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.geometry.angles import wrap_angle
from robopercept.io.csvtable import read_text
from robopercept.io.datasets.slamlog import SlamLog

__all__ = ["load_victoria_park", "read_victoria_gps"]

_H, _L = 0.76, 2.83  # encoder offset and wheelbase, m (info.txt)
_A, _B = 0.95, 0.5  # laser (and GPS antenna) ahead of the front axle and to the left, m
MAX_STEP = 1000.0  # largest plausible |dx|, |dy| (m) or |dtheta| (rad) of one odometry record
#: largest plausible sighting range (m); the SICK LMS 200 reaches 80 m
MAX_RANGE = 1000.0


def _parse(
    path: Path,
) -> tuple[list[tuple[int, int, float, float, float]], list[tuple[int, int, float, float]]]:
    odo: list[tuple[int, int, float, float, float]] = []
    lms: list[tuple[int, int, float, float]] = []
    text = read_text(path)
    for n, line in enumerate(text.splitlines(), 1):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        try:
            if f[0] == "ODOMETRY":
                if len(f) < 6:
                    raise ValueError
                rec = (int(f[1]), int(f[2]), float(f[3]), float(f[4]), float(f[5]))
                # reliability D23: NaN/Inf or absurd steps broke the solver with a LinAlgError
                if not all(np.isfinite(rec[2:])) or max(abs(v) for v in rec[2:5]) > MAX_STEP:
                    raise DatasetFormatError(
                        f"ODOMETRY step must be finite and below {MAX_STEP:g} (m, rad): {line!r}",
                        path,
                        n,
                    )
                odo.append(rec)
            elif f[0] == "LANDMARK":
                if len(f) < 5:
                    raise ValueError
                lms.append((int(f[1]), int(f[2]), float(f[3]), float(f[4])))
            else:
                raise DatasetFormatError(f"unknown record {f[0]!r}", path, n)
        except DatasetFormatError:
            raise
        except ValueError:
            raise DatasetFormatError(f"malformed {f[0]} record: {line!r}", path, n) from None
    if not odo:
        raise DatasetFormatError("no ODOMETRY records", path)
    return odo, lms


def _loadmat(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    import scipy.io

    try:
        m = scipy.io.loadmat(path)
    except (  # scipy's reader raises any of these on a damaged or foreign file
        OSError,
        ValueError,
        IndexError,
        KeyError,
        TypeError,
        EOFError,
        UnicodeDecodeError,
        NotImplementedError,
        scipy.io.matlab.MatReadError,
    ) as exc:
        raise DatasetFormatError(f"not a readable MATLAB file ({exc})", path) from None
    missing = [k for k in keys if k not in m]
    if missing:
        raise DatasetFormatError(f"missing variables {missing}", path)
    return {k: np.asarray(m[k], dtype=np.float64).ravel() for k in keys}


def read_victoria_gps(path: str | os.PathLike[str], max_jump_m: float = 3.0) -> np.ndarray:
    """GPS fixes ``(K, 3)``: time s, east m, north m, with outliers removed.

    A fix is dropped when it is more than ``max_jump_m`` from the median of its 7 neighbours in
    time or implies a speed above 25 m/s (the ACFR note says the unit was failing).
    """
    g = _loadmat(Path(path), ("timeGps", "Lo_m", "La_m"))
    t, x, y = g["timeGps"] / 1000.0, g["Lo_m"], g["La_m"]
    ok = np.isfinite(t) & np.isfinite(x) & np.isfinite(y)
    t, x, y = t[ok], x[ok], y[ok]
    if len(t) < 2:  # reliability D23: an all-NaN file gave an IndexError
        raise DatasetFormatError(f"only {len(t)} finite GPS fixes", Path(path))
    from scipy.ndimage import median_filter

    mx, my = median_filter(x, 7, mode="nearest"), median_filter(y, 7, mode="nearest")
    keep = np.hypot(x - mx, y - my) <= max_jump_m
    t, x, y = t[keep], x[keep], y[keep]
    sp = np.hypot(np.diff(x), np.diff(y)) / np.maximum(np.diff(t), 1e-3)
    keep = np.concatenate([[True], sp < 25.0])
    return np.column_stack([t[keep], x[keep], y[keep]])


def load_victoria_park(path: str | os.PathLike[str]) -> SlamLog:
    """Load the Victoria Park folder (or ``victoria_park.txt`` directly) as a :class:`SlamLog`.

    Landmark ids are the file's tree ids (kept for scoring association; pass
    ``known_association=False`` to the SLAM runner to ignore them).
    """
    p = Path(path)
    txt = p / "victoria_park.txt" if p.is_dir() else p
    if not txt.exists():
        raise InvalidInputError(f"{p}: no victoria_park.txt")
    odo, lms = _parse(txt)
    poses = [odo[0][0]] + [r[1] for r in odo]
    index = {pid: k for k, pid in enumerate(poses)}
    for n, r in enumerate(odo):
        if index.get(r[0]) != n:  # an unknown pose or a break (a KeyError before, D23)
            raise DatasetFormatError(f"ODOMETRY {r[0]} {r[1]} does not continue the chain", txt)
    d = np.array([r[2:] for r in odo])
    trans = np.hypot(d[:, 0], d[:, 1])
    rot1 = np.where(trans > 1e-9, np.arctan2(d[:, 1], d[:, 0]), 0.0)
    back = np.abs(rot1) > 0.5 * np.pi
    rot1 = np.where(back, wrap_angle(rot1 + np.pi), rot1)
    trans = np.where(back, -trans, trans)
    rot2 = wrap_angle(d[:, 2] - rot1)
    counters = {"sightings_unknown_pose": 0, "sightings_invalid": 0}
    rows = []
    for pid, k, x, y in lms:
        if pid not in index:
            counters["sightings_unknown_pose"] += 1
            continue
        r = float(np.hypot(x, y))
        if k < 0 or not (0.0 < r <= MAX_RANGE):  # NaN, 0, 1e300 m or the "unknown" id -1
            counters["sightings_invalid"] += 1
            continue
        rows.append((index[pid], k, r, np.arctan2(y, x)))
    m = np.array(rows, dtype=np.float64).reshape(-1, 4)
    o = np.argsort(m[:, 0], kind="stable")
    m = m[o]
    # time from distance travelled
    stamp = np.arange(len(poses), dtype=np.float64)
    gps = None
    root = txt.parent
    meta = {"source": "victoria_park", "time": "pose index (no aa3_dr.mat)"}
    if (root / "aa3_dr.mat").exists():
        dr = _loadmat(root / "aa3_dr.mat", ("time", "speed", "steering"))
        t = dr["time"] / 1000.0
        bad = ~(np.isfinite(t) & np.isfinite(dr["speed"]) & np.isfinite(dr["steering"]))
        if bad.any() or np.any(np.diff(t) <= 0):  # reliability D23
            what = "non-finite values" if bad.any() else "time not increasing"
            raise DatasetFormatError(f"dead reckoning has {what}", root / "aa3_dr.mat")
        vc = dr["speed"] / (1.0 - np.tan(dr["steering"]) * _H / _L)
        S = np.concatenate([[0.0], np.cumsum(np.abs(vc[:-1]) * np.diff(t))])
        S = S + 1e-9 * np.arange(len(S))  # strictly increasing for interp
        s = np.concatenate([[0.0], np.cumsum(np.abs(trans))])
        stamp = np.interp(s, S, t)
        meta.update(
            time="matched by distance travelled to aa3_dr.mat",
            path_m=float(s[-1]),
            path_dr_m=float(S[-1]),
        )
        if (root / "aa3_gpsx.mat").exists():
            gps = read_victoria_gps(root / "aa3_gpsx.mat")
            gps = gps[(gps[:, 0] >= stamp[0]) & (gps[:, 0] <= stamp[-1])]
            # poses are the rear-axle centre; the antenna sits with the laser, a ahead of the
            # front axle and b to the left (fitted from the smoothed trajectory: 3.89, 0.69 m)
            meta["gps_antenna_m"] = (_A + _L, _B)
    return SlamLog(
        name="victoria_park",
        stamp=stamp,
        odometry=np.column_stack([rot1, trans, rot2]),
        meas_step=m[:, 0].astype(np.int64),
        meas_id=m[:, 1].astype(np.int64),
        meas_z=m[:, 2:4],
        start=np.zeros(3),
        gps=gps,
        counters=counters,
        meta=meta,
    )
