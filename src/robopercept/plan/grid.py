"""Shortest paths on a grid: A* and Dijkstra, 8-connected without corner cutting, on a
:class:`~robopercept.plan.checkers.PlanningGrid` (the occupancy map inflated by the robot
radius), with an optional per-cell cost such as :func:`clearance_cost`.

A step to a neighbour costs its length (``resolution`` or ``sqrt(2) * resolution`` m) times
``1 + cost[cell entered]``; the octile-distance heuristic is then admissible and consistent, so
A* returns the same optimal cost as Dijkstra (tested against ``scipy.sparse.csgraph``). A
diagonal step is allowed only when both cells it passes between are free. The search runs
compiled with numba (``robopercept[fast]``); without it the same code runs as plain Python,
about 100x slower.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.extras import available
from robopercept.core.status import Status
from robopercept.core.validate import as_array, check_positive
from robopercept.plan.checkers import PlanningGrid

__all__ = ["GridPath", "astar", "clearance_cost", "dijkstra"]

_SQRT2 = float(np.sqrt(2.0))


@dataclass
class GridPath:
    """A path through grid cells: ``rc (K, 2)`` cells from start to goal, ``xy (K, 2)`` their
    centres (the first and last replaced by the exact start and goal), ``length`` m, ``cost``
    (the searched cost, = length without a cost map), ``expanded`` cells, ``seconds``."""

    status: Status
    rc: np.ndarray
    xy: np.ndarray
    length: float
    cost: float
    expanded: int
    seconds: float
    reason: str = ""
    meta: dict[str, object] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == Status.OK


def clearance_cost(grid: PlanningGrid, *, weight: float = 1.0, scale: float = 0.5) -> np.ndarray:
    """Per-cell cost ``(H, W)`` ``weight * exp(-(distance - robot_radius) / scale)``: paths keep
    away from obstacles where room allows (ROS costmap-style inflation decay; ``scale`` m)."""
    w = check_positive(weight, "weight", strict=False)
    s = check_positive(scale, "scale")
    slack = np.maximum(grid.distance - grid.robot_radius, 0.0)
    return w * np.exp(-slack / s)


def _search(blocked, cost, start, goal, use_h, res):
    h, w = blocked.shape
    n = h * w
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    cap = 1024
    hf = np.empty(cap)  # heap of (f, -g, cell)
    hg = np.empty(cap)
    hi = np.empty(cap, dtype=np.int64)
    size = 0
    gr, gc = goal // w, goal % w
    dr = np.array([-1, 1, 0, 0, -1, -1, 1, 1])
    dc = np.array([0, 0, -1, 1, -1, 1, -1, 1])
    step = np.array([1.0, 1.0, 1.0, 1.0, _SQRT2, _SQRT2, _SQRT2, _SQRT2]) * res
    g[start] = 0.0
    hf[0] = 0.0
    hg[0] = 0.0
    hi[0] = start
    size = 1
    expanded = 0
    while size > 0:
        cur = hi[0]
        cur_g = -hg[0]
        size -= 1
        if size > 0:  # sift the last element down from the root
            lf, lg, li = hf[size], hg[size], hi[size]
            k = 0
            while True:
                c = 2 * k + 1
                if c >= size:
                    break
                if c + 1 < size and (
                    hf[c + 1] < hf[c] or (hf[c + 1] == hf[c] and hg[c + 1] < hg[c])
                ):
                    c += 1
                if hf[c] < lf or (hf[c] == lf and hg[c] < lg):
                    hf[k], hg[k], hi[k] = hf[c], hg[c], hi[c]
                    k = c
                else:
                    break
            hf[k], hg[k], hi[k] = lf, lg, li
        if closed[cur] or cur_g > g[cur]:
            continue
        closed[cur] = True
        expanded += 1
        if cur == goal:
            break
        r, c0 = cur // w, cur % w
        for k in range(8):
            nr, nc = r + dr[k], c0 + dc[k]
            if nr < 0 or nr >= h or nc < 0 or nc >= w or blocked[nr, nc]:
                continue
            if k >= 4 and (blocked[r + dr[k], c0] or blocked[r, c0 + dc[k]]):
                continue  # no corner cutting
            nb = nr * w + nc
            if closed[nb]:
                continue
            ng = cur_g + step[k] * (1.0 + cost[nr, nc])
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                f = ng
                if use_h:
                    ar, ac = abs(nr - gr), abs(nc - gc)
                    f += res * (max(ar, ac) + (_SQRT2 - 1.0) * min(ar, ac))
                if size == cap:
                    cap *= 2
                    nf = np.empty(cap)
                    ng2 = np.empty(cap)
                    ni = np.empty(cap, dtype=np.int64)
                    nf[:size] = hf[:size]
                    ng2[:size] = hg[:size]
                    ni[:size] = hi[:size]
                    hf, hg, hi = nf, ng2, ni
                j = size  # sift up
                size += 1
                while j > 0:
                    p = (j - 1) // 2
                    if f < hf[p] or (f == hf[p] and -ng < hg[p]):
                        hf[j], hg[j], hi[j] = hf[p], hg[p], hi[p]
                        j = p
                    else:
                        break
                hf[j], hg[j], hi[j] = f, -ng, nb
    return parent, g[goal], expanded


@cache
def _kernel(compiled: bool):
    if compiled:
        import numba

        return numba.njit(cache=True, nogil=True)(_search)
    return _search


def _use_numba() -> bool:
    return os.environ.get("ROBOPERCEPT_NO_NUMBA", "") in ("", "0") and available("numba")


def _endpoint(grid: PlanningGrid, xy: object, name: str) -> tuple[np.ndarray, int, bool, bool]:
    p = as_array(xy, name, shape=(2,))
    rc, inside = grid.world_to_cell(p)
    if not inside[0]:
        return p, -1, False, False
    r, c = int(rc[0, 0]), int(rc[0, 1])
    return p, r * grid.shape[1] + c, True, not bool(grid.blocked[r, c])


def astar(
    grid: PlanningGrid,
    start: object,
    goal: object,
    *,
    cost: np.ndarray | None = None,
    heuristic: bool = True,
    compiled: bool | None = None,
) -> GridPath:
    """Optimal 8-connected path from world point ``start (2,)`` to ``goal (2,)`` m.

    ``cost (H, W)`` >= 0 is an extra cost per metre driven in a cell (e.g. :func:`clearance_cost`).
    Returns status ``blocked`` (start or goal outside the grid or in an inflated obstacle; the
    reason says which) or ``unreachable`` (no path) with an empty path; never raises for those.
    ``compiled=False`` forces the plain-Python search (default: numba when installed).
    """
    if not isinstance(grid, PlanningGrid):
        raise InvalidInputError(f"grid: expected a PlanningGrid, got {type(grid).__name__}")
    if cost is None:
        cost_arr = np.zeros(grid.shape)
    else:
        cost_arr = as_array(cost, "cost", shape=grid.shape)
        if np.any(cost_arr < 0):
            raise InvalidInputError(
                f"cost: must be >= 0 everywhere (the heuristic stays admissible), min {cost_arr.min()!r}"
            )
    t0 = time.perf_counter()
    s_xy, s, s_in, s_free = _endpoint(grid, start, "start")
    g_xy, g, g_in, g_free = _endpoint(grid, goal, "goal")
    empty = GridPath(
        Status.BLOCKED, np.zeros((0, 2), np.int64), np.zeros((0, 2)), np.inf, np.inf, 0, 0.0
    )
    for name, xy, inside, free in (("start", s_xy, s_in, s_free), ("goal", g_xy, g_in, g_free)):
        if not inside:
            empty.reason = f"{name} {xy.tolist()} lies outside the grid"
            return empty
        if not free:
            empty.reason = (
                f"{name} {xy.tolist()} lies in an obstacle or within the robot radius "
                f"({grid.robot_radius} m) of one"
            )
            return empty
    compiled = _use_numba() if compiled is None else compiled
    parent, total, expanded = _kernel(bool(compiled))(
        np.ascontiguousarray(grid.blocked),
        np.ascontiguousarray(cost_arr),
        s,
        g,
        heuristic,
        grid.resolution,
    )
    seconds = time.perf_counter() - t0
    if not np.isfinite(total):
        empty.status = Status.UNREACHABLE
        empty.reason = "no collision-free path connects start and goal"
        empty.expanded, empty.seconds = int(expanded), seconds
        return empty
    cells = [g]
    while cells[-1] != s:
        cells.append(int(parent[cells[-1]]))
    idx = np.array(cells[::-1], dtype=np.int64)
    rc = np.stack([idx // grid.shape[1], idx % grid.shape[1]], axis=1)
    xy = grid.cell_to_world(rc)
    xy[0], xy[-1] = s_xy, g_xy
    length = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    return GridPath(Status.OK, rc, xy, length, float(total), int(expanded), seconds)


def dijkstra(
    grid: PlanningGrid,
    start: object,
    goal: object,
    *,
    cost: np.ndarray | None = None,
    compiled: bool | None = None,
) -> GridPath:
    """:func:`astar` without the heuristic (uniform-cost search; same optimal cost)."""
    return astar(grid, start, goal, cost=cost, heuristic=False, compiled=compiled)
