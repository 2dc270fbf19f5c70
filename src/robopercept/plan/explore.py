"""Frontier-based exploration (Yamauchi 1997): frontiers of an occupancy map and the next goal.

A frontier cell is a known-free cell with an unknown 4-neighbour; 8-connected frontier cells
form a frontier. The goal is the reachable frontier that is cheapest by ``distance - gain *
size`` (straight-line distance to its centroid, size in m of frontier), driven to through
known-free space only: the goal point is the C-space free cell nearest the frontier's centroid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.plan.checkers import PlanningGrid
from robopercept.types import GridMap

__all__ = ["Frontier", "find_frontiers", "frontier_goals"]


@dataclass(frozen=True)
class Frontier:
    """One frontier: its cells ``rc (K, 2)``, centroid ``(2,)`` m and length ``size_m``."""

    cells: np.ndarray
    centroid: np.ndarray
    size_m: float


def find_frontiers(
    grid: GridMap, *, free_below: float = 0.35, known_above: float = 0.65, min_size: float = 0.3
) -> list[Frontier]:
    """Frontiers of an occupancy map, largest first.

    A cell is free when its probability is below ``free_below``, unknown when it lies between
    ``free_below`` and ``known_above`` (never observed: exactly 0.5). Frontiers shorter than
    ``min_size`` m (cells x resolution) are dropped.
    """
    import cv2

    if not isinstance(grid, GridMap) or grid.log_odds is None:
        raise InvalidInputError("grid: expected an occupancy GridMap (log-odds layer)")
    p = grid.probability()
    free = p < free_below
    unknown = (p >= free_below) & (p <= known_above)
    u8 = unknown.astype(np.uint8)
    cross = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)
    near_unknown = cv2.dilate(u8, cross, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
    edge = (free & near_unknown).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(edge, connectivity=8)
    out = []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] * grid.resolution < min_size:
            continue
        rc = np.argwhere(labels == k)
        xy = grid.origin.act((rc[:, ::-1] + 0.5) * grid.resolution)
        out.append(Frontier(rc, xy.mean(0), float(len(rc) * grid.resolution)))
    return sorted(out, key=lambda f: -f.size_m)


def frontier_goals(
    frontiers: list[Frontier],
    planning: PlanningGrid,
    robot_xy: np.ndarray,
    *,
    gain: float = 1.0,
    reach: float = 1.0,
) -> list[tuple[np.ndarray, Frontier]]:
    """Candidate goals ``(xy (2,), frontier)``, best first (lowest ``distance - gain * size``).

    Each goal is the C-space free cell of ``planning`` nearest the frontier's centroid; a
    frontier with no free cell within ``reach`` m is left out (it is behind an obstacle or too
    narrow for the robot).
    """
    from scipy.spatial import cKDTree

    free_rc = np.argwhere(~planning.blocked)
    if not len(free_rc) or not frontiers:
        return []
    free_xy = planning.origin.act((free_rc[:, ::-1] + 0.5) * planning.resolution)
    tree = cKDTree(free_xy)
    r = np.asarray(robot_xy, float)[:2]
    cands = []
    for f in frontiers:
        d, i = tree.query(f.centroid)
        if d > reach:
            continue
        goal = free_xy[i]
        cands.append((float(np.linalg.norm(goal - r)) - gain * f.size_m, goal, f))
    cands.sort(key=lambda c: c[0])
    return [(g, f) for _, g, f in cands]
