"""Log-odds occupancy grids from laser scans with poses, and ROS ``map_server`` files.

Inverse sensor model: every cell a beam passes through before its end point gets ``l_free``,
the end cell ``l_occ``; a max-range beam (no return) clears up to ``clear_range`` and marks
nothing. Log-odds are clamped to ``clamp`` so a map can still change. Beams are traversed by
sampling at half a cell along each beam — all beams of a batch of scans at once (ragged, flat
index arrays), with one update per (beam, cell).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError, ShapeError
from robopercept.geometry import SE2
from robopercept.types import GridMap

__all__ = [
    "integrate_scans",
    "load_map_server",
    "occupancy_grid",
    "save_map_server",
    "ternary",
]


def integrate_scans(
    grid: GridMap,
    poses: np.ndarray,
    ranges: np.ndarray,
    angles: np.ndarray,
    *,
    max_range: float,
    clear_range: float = 20.0,
    l_occ: float = 0.85,
    l_free: float = -0.4,
    clamp: tuple[float, float] = (-5.0, 5.0),
    batch: int = 64,
) -> GridMap:
    """Add scans to ``grid.log_odds`` in place.

    Parameters
    ----------
    poses : (N, 3)
        Laser poses in the map frame (x, y m, theta rad).
    ranges : (N, B)
        m; ``>= max_range`` (or NaN) is a beam with no return.
    angles : (B,)
        Beam angles in the laser frame, rad.
    max_range : float
        The sensor's no-return value.
    clear_range : float
        Beams are used up to this length (a no-return beam clears up to it).
    """
    if grid.log_odds is None:
        raise InvalidInputError("grid: expected an occupancy map (log_odds layer)")
    p = np.asarray(poses, float)
    r = np.asarray(ranges, float)
    a = np.asarray(angles, float)
    if p.ndim != 2 or p.shape[1] != 3 or r.shape != (p.shape[0], a.size):
        raise ShapeError(
            f"poses (N, 3), ranges (N, B), angles (B,); got {p.shape}, {r.shape}, {a.shape}"
        )
    lo = grid.log_odds.reshape(-1)
    h, w = grid.shape
    inv = grid.origin.inverse()
    step = grid.resolution / 2
    for s in range(0, p.shape[0], batch):
        pp, rr = p[s : s + batch], r[s : s + batch]
        hit = np.isfinite(rr) & (rr < max_range) & (rr > 0)
        noret = ~np.isfinite(rr) | (rr >= max_range)
        length = np.where(noret, clear_range, np.clip(np.nan_to_num(rr), 0.0, clear_range))
        hit &= rr <= clear_range
        ang = pp[:, 2:3] + a[None, :]
        cos_b, sin_b = np.cos(ang).ravel(), np.sin(ang).ravel()  # per beam
        ox, oy = np.repeat(pp[:, 0], a.size), np.repeat(pp[:, 1], a.size)  # beam origins
        ns = np.ceil(length / step).astype(np.int64).ravel()  # samples per beam
        beam = np.repeat(np.arange(ns.size), ns)
        first = np.cumsum(ns) - ns
        k = np.arange(beam.size) - first[beam]
        d = (k + 0.5) * step
        xy = np.column_stack([ox[beam] + d * cos_b[beam], oy[beam] + d * sin_b[beam]])
        local = inv.act(xy)
        col = np.floor(local[:, 0] / grid.resolution).astype(np.int64)
        row = np.floor(local[:, 1] / grid.resolution).astype(np.int64)
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        flat = np.where(inside, row * w + col, -1)
        # one update per (beam, cell): the first sample of each run of one cell along a beam
        new = np.ones(flat.size, bool)
        new[1:] = (flat[1:] != flat[:-1]) | (beam[1:] != beam[:-1])
        # the end cell of a returning beam is occupied; every other traversed cell is free
        end_cell = np.full(ns.size, -1)
        hb = np.flatnonzero(hit.ravel() & (ns > 0))
        rh = rr.ravel()[hb]
        endxy = np.column_stack([ox[hb] + rh * cos_b[hb], oy[hb] + rh * sin_b[hb]])
        erc, ein = (
            grid.world_to_cell(endxy) if hb.size else (np.zeros((0, 2), int), np.zeros(0, bool))
        )
        end_cell[hb[ein]] = erc[ein, 0] * w + erc[ein, 1]
        free = new & (flat >= 0) & (flat != end_cell[beam])
        lo += l_free * np.bincount(flat[free], minlength=lo.size)
        occ = end_cell[end_cell >= 0]
        lo += l_occ * np.bincount(occ, minlength=lo.size)
        np.clip(lo, clamp[0], clamp[1], out=lo)
    return grid


def occupancy_grid(
    poses: np.ndarray,
    ranges: np.ndarray,
    angles: np.ndarray,
    *,
    max_range: float,
    resolution: float = 0.05,
    clear_range: float = 20.0,
    margin: float = 1.0,
    bounds: tuple[float, float, float, float] | None = None,
    **model: float,
) -> GridMap:
    """A new occupancy map of every scan.

    The extent covers all end points (+ ``margin`` m) unless ``bounds = (xmin, ymin, xmax,
    ymax)`` is given.
    """
    p = np.asarray(poses, float)
    r = np.asarray(ranges, float)
    if bounds is None:
        use = np.isfinite(r) & (r < min(max_range, clear_range))
        a = p[:, 2:3] + np.asarray(angles)[None, :]
        ex = np.where(use, p[:, 0:1] + r * np.cos(a), np.nan)
        ey = np.where(use, p[:, 1:2] + r * np.sin(a), np.nan)
        xs = np.r_[p[:, 0], ex[use]]
        ys = np.r_[p[:, 1], ey[use]]
        bounds = (xs.min() - margin, ys.min() - margin, xs.max() + margin, ys.max() + margin)
    x0, y0, x1, y1 = bounds
    if not (x1 > x0 and y1 > y0):
        raise InvalidInputError(f"empty map bounds {bounds}")
    cells = (x1 - x0) * (y1 - y0) / resolution**2
    if cells > 2e8:
        raise InvalidInputError(
            f"a {x1 - x0:.0f} x {y1 - y0:.0f} m map at {resolution} m is {cells:.2g} cells (> 2e8): use a coarser resolution"
        )
    g = GridMap.zeros(x1 - x0, y1 - y0, resolution, origin=SE2(x0, y0, 0.0))
    return integrate_scans(g, p, r, angles, max_range=max_range, clear_range=clear_range, **model)


def ternary(grid: GridMap, occupied: float = 0.65, free: float = 0.196) -> np.ndarray:
    """(H, W) int8: 100 occupied, 0 free, -1 unknown (ROS ``OccupancyGrid`` values)."""
    p = grid.probability()
    out = np.full(p.shape, -1, np.int8)
    out[p >= occupied] = 100
    out[p <= free] = 0
    return out


def save_map_server(
    grid: GridMap, yaml_path: str | os.PathLike[str], *, occupied: float = 0.65, free: float = 0.196
) -> tuple[Path, Path]:
    """Write ``map.pgm`` + ``map.yaml`` (ROS map_server, trinary) atomically."""
    import cv2

    from robopercept.core.atomic import atomic_write_bytes, atomic_write_text

    yp = Path(yaml_path)
    pgm = yp.with_suffix(".pgm")
    t = ternary(grid, occupied, free)
    img = np.full(t.shape, 205, np.uint8)
    img[t == 0] = 254
    img[t == 100] = 0
    ok, buf = cv2.imencode(".pgm", img[::-1])  # map_server: first image row is the top (max y)
    if not ok:
        raise InvalidInputError("cannot encode the map as PGM")
    atomic_write_bytes(pgm, buf.tobytes())
    o = grid.origin
    atomic_write_text(
        yp,
        f"image: {pgm.name}\nresolution: {grid.resolution}\norigin: [{o.x}, {o.y}, {o.theta}]\n"
        f"negate: 0\noccupied_thresh: {occupied}\nfree_thresh: {free}\nmode: trinary\n",
    )
    return pgm, yp


def load_map_server(yaml_path: str | os.PathLike[str]) -> GridMap:
    """Read a ROS map_server ``map.yaml`` (+ its image) as an occupancy GridMap.

    Occupied cells get the log-odds of 0.9, free ones of 0.1, unknown ones 0.
    """
    import cv2
    import yaml

    yp = Path(yaml_path)
    try:
        meta = yaml.safe_load(yp.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise DatasetFormatError(f"cannot read map yaml ({e})", yp) from None
    if not isinstance(meta, dict) or not {"image", "resolution", "origin"} <= set(meta):
        raise DatasetFormatError("map yaml needs image, resolution and origin", yp)
    try:
        res = float(meta["resolution"])
        ox, oy, oth = (float(v) for v in meta["origin"])
        occ_t = float(meta.get("occupied_thresh", 0.65))
        free_t = float(meta.get("free_thresh", 0.196))
        negate = int(meta.get("negate", 0))
    except (TypeError, ValueError):
        raise DatasetFormatError(
            "resolution, origin [x, y, yaw] and thresholds must be numbers", yp
        ) from None
    img_path = (yp.parent / str(meta["image"])).resolve()
    data = np.fromfile(img_path, np.uint8) if img_path.is_file() else np.zeros(0, np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if img is None:
        raise DatasetFormatError(f"map image {img_path} missing or unreadable", yp)
    occ = (255 - img.astype(float)) / 255.0 if not negate else img.astype(float) / 255.0
    occ = occ[::-1]
    lo = np.zeros(occ.shape)
    lo[occ > occ_t] = np.log(9.0)
    lo[occ < free_t] = -np.log(9.0)
    return GridMap(SE2(ox, oy, oth), res, log_odds=lo)
