"""Collision checkers for planning.

A grid's configuration space, a 2-D world of segments and circles for a disc robot, and any point
test (joint space).

Every checker has ``dim``, ``bounds (dim, 2)`` (the sampling box) and ``clearance(q (N, dim)) ->
(N,)``: how far a configuration is from collision (m for the 2-D checkers; free iff >= 0).
Segments are checked by sampling at the checker's ``step``; :func:`segments_clearance` is the
shared vectorised sampler. A checker whose clearance is ``lipschitz``-continuous (the 2-D ones)
gets a guaranteed bound: the smallest sample minus ``lipschitz * step / 2`` is never above the
true minimum along the segment, so a segment called free is free everywhere, not only at the
samples.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from scipy import ndimage

from robopercept.core.errors import InvalidInputError
from robopercept.core.jit import compiled as _compiled
from robopercept.core.jit import use_numba
from robopercept.core.validate import as_array, as_points, check_positive
from robopercept.geometry import SE2
from robopercept.types import GridMap

__all__ = [
    "CollisionChecker",
    "DiscWorld",
    "PlanningGrid",
    "PointChecker",
    "segments_clearance",
    "segments_free",
]


@runtime_checkable
class CollisionChecker(Protocol):
    """What the planners need from a world: a sampling box and a clearance per configuration."""

    dim: int
    bounds: np.ndarray
    step: float
    lipschitz: float

    def clearance(self, q: np.ndarray) -> np.ndarray:
        """Clearance ``(N,)`` of configurations ``(N, dim)``; free iff ``>= 0``."""
        ...


def segments_clearance(checker: CollisionChecker, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest clearance ``(N,)`` along segments ``a[i] -> b[i]`` (each ``(N, dim)``).

    Sampled every ``checker.step`` (end points included) and lowered by ``lipschitz * spacing /
    2``, so that it bounds the continuous minimum from below.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if len(a) == 0:
        return np.zeros(0)
    d = b - a
    lip = float(getattr(checker, "lipschitz", 0.0))
    if len(a) == 1:  # the planners' common case: skip the ragged bookkeeping
        length = float(np.sqrt(d[0] @ d[0]))
        k = max(int(np.ceil(length / checker.step)), 1)
        pts = a[0] + (np.arange(k + 1) / k)[:, None] * d[0]
        return np.array([checker.clearance(pts).min() - lip * 0.5 * length / k])
    n = np.maximum(np.ceil(np.linalg.norm(d, axis=1) / checker.step).astype(np.int64), 1) + 1
    seg = np.repeat(np.arange(len(a)), n)
    start = np.concatenate([[0], np.cumsum(n)[:-1]])
    t = (np.arange(n.sum()) - start[seg]) / (n[seg] - 1)
    pts = a[seg] + t[:, None] * d[seg]
    low = np.minimum.reduceat(checker.clearance(pts), start)
    if lip:
        low = low - lip * 0.5 * np.linalg.norm(d, axis=1) / (n - 1)
    return low


def segments_free(
    checker: CollisionChecker, a: np.ndarray, b: np.ndarray, min_clearance: float | np.ndarray = 0.0
) -> np.ndarray:
    """True ``(N,)`` where the whole segment keeps at least ``min_clearance``."""
    return segments_clearance(checker, a, b) >= min_clearance


def _bounds(bounds: object, dim: int) -> np.ndarray:
    b = as_array(bounds, "bounds", shape=(dim, 2))
    if np.any(b[:, 1] <= b[:, 0]):
        raise InvalidInputError(f"bounds: each row must be (low, high) with low < high, got {b}")
    return b


@dataclass
class PlanningGrid:
    """The configuration space of a disc robot on an occupancy grid.

    ``occupied (H, W)`` bool are the obstacle cells (``unknown`` cells count as obstacles unless
    built with ``unknown="free"``); ``distance (H, W)`` m is each cell centre's distance to the
    nearest obstacle cell's edge (``-resolution / 2`` on obstacle cells); ``blocked`` = occupied
    or closer than ``robot_radius`` (what A* searches). :meth:`clearance` interpolates
    ``distance`` bilinearly between cell centres (continuous, ``lipschitz`` = sqrt 2), so sampled
    segment checks are guaranteed.
    Cell ``(r, c)`` follows :class:`~robopercept.types.GridMap` (``origin``, ``resolution``).
    """

    occupied: np.ndarray
    resolution: float
    origin: SE2
    robot_radius: float = 0.0

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied)
        if occ.ndim != 2 or occ.size == 0 or occ.dtype != bool:
            raise InvalidInputError(
                f"PlanningGrid.occupied: expected a non-empty (H, W) bool array, got shape {occ.shape} dtype {occ.dtype}"
            )
        self.occupied = occ
        self.resolution = check_positive(self.resolution, "resolution")
        self.robot_radius = check_positive(self.robot_radius, "robot_radius", strict=False)
        if occ.any():
            edt = ndimage.distance_transform_edt(~occ) * self.resolution
            self.distance = np.maximum(edt - 0.5 * self.resolution, 0.0)
        else:
            self.distance = np.full(occ.shape, np.inf)
        self.distance[occ] = -0.5 * self.resolution  # inside an obstacle cell
        self.blocked = self.distance < self.robot_radius
        self.dim = 2
        self.step = 0.25 * self.resolution
        self.lipschitz = float(np.sqrt(2.0))
        h, w = occ.shape
        corners = self.origin.act(
            np.array([[0, 0], [w, 0], [w, h], [0, h]], dtype=np.float64) * self.resolution
        )
        self.bounds = np.stack([corners.min(0), corners.max(0)], axis=1)
        inv = self.origin.inverse()
        c, s = np.cos(inv.theta), np.sin(inv.theta)
        # world -> (col, row) cell coordinates, applied without validation in clearance()
        self._to_cell = np.array([[c, -s], [s, c]]).T / self.resolution
        self._to_cell_t = np.array([inv.x, inv.y]) / self.resolution - 0.5  # from cell centres
        self._numba = use_numba()

    @classmethod
    def from_gridmap(
        cls,
        grid: GridMap,
        *,
        robot_radius: float = 0.0,
        occupied_above: float = 0.65,
        free_below: float = 0.35,
        unknown: str = "blocked",
    ) -> PlanningGrid:
        """C-space of an occupancy ``GridMap``.

        Cells with probability > ``occupied_above`` are obstacles; cells between the
        thresholds are unknown (``unknown="blocked"|"free"``).
        """
        if not isinstance(grid, GridMap):
            raise InvalidInputError(f"grid: expected a GridMap, got {type(grid).__name__}")
        if unknown not in ("blocked", "free"):
            raise InvalidInputError(f"unknown: expected 'blocked' or 'free', got {unknown!r}")
        p = grid.probability()
        occ = p > occupied_above
        if unknown == "blocked":
            occ |= p >= free_below
        return cls(occ, grid.resolution, grid.origin, robot_radius)

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(H, W)`` in cells."""
        return self.occupied.shape  # type: ignore[return-value]

    def world_to_cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cells ``rc (N, 2)`` of world points ``(N, 2)`` m and an ``inside (N,)`` mask."""
        local = self.origin.inverse().act(as_points(xy, "xy", 2))
        rc = np.floor(local[:, ::-1] / self.resolution).astype(np.int64)
        h, w = self.shape
        inside = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
        return rc, inside

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """World coordinates ``(N, 2)`` m of cell centres ``rc (N, 2)``."""
        return self.origin.act((np.asarray(rc, dtype=np.float64)[:, ::-1] + 0.5) * self.resolution)

    def clearance(self, q: np.ndarray) -> np.ndarray:
        """Distance beyond the robot radius ``(N,)`` m of points ``(N, 2)`` (nearest cell).

        ``-1`` outside the grid; bilinear between cell centres (edge cells extend to the
        border).

        Inner-loop method: ``q`` is not validated.
        """
        q = np.asarray(q, dtype=np.float64)
        if self._numba:
            out = np.empty(len(q))
            _compiled(_bilinear)(
                self.distance, q, self._to_cell, self._to_cell_t, self.robot_radius, out
            )
            return out
        f = q @ self._to_cell + self._to_cell_t  # (col, row)
        h, w = self.distance.shape
        inside = (f[:, 0] >= -0.5) & (f[:, 0] < w - 0.5) & (f[:, 1] >= -0.5) & (f[:, 1] < h - 0.5)
        fx = np.clip(f[:, 0], 0.0, w - 1.0)
        fy = np.clip(f[:, 1], 0.0, h - 1.0)
        x0 = np.minimum(fx.astype(np.int64), max(w - 2, 0))
        y0 = np.minimum(fy.astype(np.int64), max(h - 2, 0))
        x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
        tx, ty = fx - x0, fy - y0
        d = self.distance
        val = (d[y0, x0] * (1 - tx) + d[y0, x1] * tx) * (1 - ty) + (
            d[y1, x0] * (1 - tx) + d[y1, x1] * tx
        ) * ty
        return np.where(inside, val - self.robot_radius, -1.0)


def _bilinear(d, q, a, t, radius, out):
    """Compiled twin of :meth:`PlanningGrid.clearance`'s numpy path (same arithmetic)."""
    h, w = d.shape
    for i in range(q.shape[0]):
        fx = q[i, 0] * a[0, 0] + q[i, 1] * a[1, 0] + t[0]
        fy = q[i, 0] * a[0, 1] + q[i, 1] * a[1, 1] + t[1]
        if not (fx >= -0.5 and fx < w - 0.5 and fy >= -0.5 and fy < h - 0.5):
            out[i] = -1.0
            continue
        fx = min(max(fx, 0.0), w - 1.0)
        fy = min(max(fy, 0.0), h - 1.0)
        x0 = min(int(fx), max(w - 2, 0))
        y0 = min(int(fy), max(h - 2, 0))
        x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
        tx, ty = fx - x0, fy - y0
        out[i] = (
            (d[y0, x0] * (1 - tx) + d[y0, x1] * tx) * (1 - ty)
            + (d[y1, x0] * (1 - tx) + d[y1, x1] * tx) * ty
            - radius
        )


@dataclass
class DiscWorld:
    """A 2-D world of primitives for a disc robot, with exact point distances.

    Line segments ``(S, 4)`` (x0 y0 x1 y1) and circles ``(C, 3)`` (x y r), a robot of
    ``robot_radius`` m, sampled within ``bounds (2, 2)``.

    ``inside`` is an optional point test ``(N, 2) -> (N,) bool`` for solid regions (points inside
    a closed polygon such as a shelf footprint are in collision even far from its edges).
    """

    segments: np.ndarray
    circles: np.ndarray
    bounds: np.ndarray
    robot_radius: float = 0.0
    step: float = 0.02
    inside: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self) -> None:
        self.segments = as_array(self.segments, "segments", shape=(None, 4))
        self.circles = as_array(self.circles, "circles", shape=(None, 3))
        self.bounds = _bounds(self.bounds, 2)
        self.robot_radius = check_positive(self.robot_radius, "robot_radius", strict=False)
        self.step = check_positive(self.step, "step")
        self.dim = 2
        self.lipschitz = 1.0  # a distance field

    def clearance(self, q: np.ndarray) -> np.ndarray:
        """Distance ``(N,)`` m from points ``(N, 2)`` to the nearest primitive minus the robot radius.

        Negative inside a solid region or outside ``bounds``.
        """
        xy = np.asarray(q, dtype=np.float64)
        d = np.full(len(xy), np.inf)
        for chunk in range(0, len(xy), 4096):
            p = xy[chunk : chunk + 4096]
            if len(self.segments):
                a, ab = self.segments[:, :2], self.segments[:, 2:] - self.segments[:, :2]
                t = np.clip(
                    np.einsum("nsk,sk->ns", p[:, None] - a, ab)
                    / np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-18),
                    0.0,
                    1.0,
                )
                diff = p[:, None] - a - t[..., None] * ab
                d[chunk : chunk + 4096] = np.sqrt(np.einsum("nsk,nsk->ns", diff, diff).min(1))
            if len(self.circles):
                dc = (
                    np.linalg.norm(p[:, None] - self.circles[None, :, :2], axis=2)
                    - self.circles[None, :, 2]
                )
                d[chunk : chunk + 4096] = np.minimum(d[chunk : chunk + 4096], dc.min(1))
        d = d - self.robot_radius
        if self.inside is not None:
            d = np.where(self.inside(xy), -np.abs(d) - self.robot_radius, d)
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        out = np.any((xy < lo) | (xy > hi), axis=1)
        d[out] = -1.0
        return d


@dataclass
class PointChecker:
    """Any configuration space (an arm's joints).

    ``is_free(q (N, D)) -> (N,) bool`` within ``bounds (D, 2)``, segments sampled every ``step``
    (rad for joints).
    """

    is_free: Callable[[np.ndarray], np.ndarray]
    bounds: np.ndarray
    step: float = 0.05

    def __post_init__(self) -> None:
        b = as_array(self.bounds, "bounds", shape=(None, 2))
        self.bounds = _bounds(b, len(b))
        self.step = check_positive(self.step, "step")
        self.dim = len(self.bounds)
        self.lipschitz = 0.0  # no continuity known: segments are checked at the samples only

    def clearance(self, q: np.ndarray) -> np.ndarray:
        """``0`` where free, ``-1`` in collision or outside ``bounds`` ``(N,)``."""
        q = np.asarray(q, dtype=np.float64)
        ok = np.all((q >= self.bounds[:, 0]) & (q <= self.bounds[:, 1]), axis=1)
        free = np.zeros(len(q), dtype=bool)
        if ok.any():
            free[ok] = np.asarray(self.is_free(q[ok]), dtype=bool)
        return np.where(free, 0.0, -1.0)
