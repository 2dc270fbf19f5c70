"""Shortest paths on a grid.

A* and Dijkstra, 8-connected without corner cutting, on a
:class:`~robopercept.plan.checkers.PlanningGrid` (the occupancy map inflated by the robot radius),
with an optional per-cell cost such as :func:`clearance_cost`.

A step to a neighbour costs its length (``resolution`` or ``sqrt(2) * resolution`` m) times
``1 + cost[cell entered]``; the octile-distance heuristic is then admissible and consistent, so
A* returns the same optimal cost as Dijkstra (tested against ``scipy.sparse.csgraph``). A
diagonal step is allowed only when both cells it passes between are free. The search runs
compiled with numba (``robopercept[fast]``); without it the same code runs as plain Python,
about 100x slower.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.jit import compiled as _compiled
from robopercept.core.jit import use_numba
from robopercept.core.status import Status
from robopercept.core.validate import as_array, check_positive
from robopercept.plan.checkers import PlanningGrid

__all__ = ["GridPath", "astar", "clearance_cost", "dijkstra"]

_SQRT2 = float(np.sqrt(2.0))


@dataclass
class GridPath:
    """A path through grid cells.

    ``rc (K, 2)`` cells from start to goal, ``xy (K, 2)`` their centres (the first and last
    replaced by the exact start and goal), ``length`` m, ``cost`` (the searched cost, = length
    without a cost map), ``expanded`` cells, ``seconds``.
    """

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
        """True when the status is ``ok``."""
        return self.status == Status.OK


def clearance_cost(grid: PlanningGrid, *, weight: float = 1.0, scale: float = 0.5) -> np.ndarray:
    """Per-cell cost ``(H, W)`` ``weight * exp(-(distance - robot_radius) / scale)``.

    Paths keep away from obstacles where room allows (ROS costmap-style inflation decay;
    ``scale`` m).
    """
    w = check_positive(weight, "weight", strict=False)
    s = check_positive(scale, "scale")
    slack = np.maximum(grid.distance - grid.robot_radius, 0.0)
    return w * np.exp(-slack / s)


def _search(free, cost, has_cost, wp, start, goal, use_h, res, cut_corners):
    """A* over a grid padded with one blocked cell on every side.

    Flattened row-major with padded width ``wp``: no bounds checks; neighbours are fixed index
    offsets.
    """
    n = free.shape[0]
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int32)
    closed = np.zeros(n, dtype=np.bool_)
    cap = 1024
    hf = np.empty(cap)  # binary heap keyed by (f, -g): ties go to the deeper node
    hg = np.empty(cap)
    hi = np.empty(cap, dtype=np.int64)
    gr, gc = goal // wp, goal % wp
    off = np.array([-wp, wp, -1, 1, -wp - 1, -wp + 1, wp - 1, wp + 1])
    side_a = np.array([0, 0, 0, 0, -wp, -wp, wp, wp])  # the two cells a diagonal passes between
    side_b = np.array([0, 0, 0, 0, -1, 1, -1, 1])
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
        for k in range(8):
            nb = cur + off[k]
            if not free[nb] or closed[nb]:
                continue
            if k >= 4 and not cut_corners and not (free[cur + side_a[k]] and free[cur + side_b[k]]):
                continue  # no corner cutting
            ng = cur_g + (step[k] * (1.0 + cost[nb]) if has_cost else step[k])
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                f = ng
                if use_h:
                    ar = abs(nb // wp - gr)
                    ac = abs(nb % wp - gc)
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


def _padded_free(grid: PlanningGrid) -> np.ndarray:
    """Free cells with a blocked border, flattened (cached on the grid, rebuilt if it changed)."""
    key = (id(grid.blocked), grid.blocked.shape)
    cached = getattr(grid, "_astar_free", None)
    if cached is None or cached[0] != key:
        h, w = grid.shape
        free = np.zeros((h + 2, w + 2), dtype=np.bool_)
        free[1:-1, 1:-1] = ~grid.blocked
        cached = (key, free.ravel())
        grid._astar_free = cached  # type: ignore[attr-defined]
    return cached[1]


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
    corner_cutting: bool = False,
    compiled: bool | None = None,
) -> GridPath:
    """Optimal 8-connected path from world point ``start (2,)`` to ``goal (2,)`` m.

    ``cost (H, W)`` >= 0 is an extra cost per metre driven in a cell (e.g. :func:`clearance_cost`).
    Returns status ``blocked`` (start or goal outside the grid or in an inflated obstacle; the
    reason says which) or ``unreachable`` (no path) with an empty path; never raises for those.
    ``corner_cutting=True`` also allows diagonal steps between two blocked cells (a disc robot
    cannot take them; for comparison with planners that do). ``compiled=False`` forces the plain-Python search (default: numba when installed).
    """
    if not isinstance(grid, PlanningGrid):
        raise InvalidInputError(f"grid: expected a PlanningGrid, got {type(grid).__name__}")
    if cost is not None:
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
    compiled = use_numba() if compiled is None else compiled
    h, w = grid.shape
    wp = w + 2
    if (h + 2) * wp >= 2**31:
        raise InvalidInputError(
            f"grid: {h} x {w} cells is beyond the search's 2^31-cell index range"
        )
    free = _padded_free(grid)
    if cost is None:
        cost_p = np.zeros(1)
    else:
        cost_p = np.zeros((h + 2, wp))
        cost_p[1:-1, 1:-1] = cost_arr
        cost_p = cost_p.ravel()
    ps = (s // w + 1) * wp + s % w + 1
    pg = (g // w + 1) * wp + g % w + 1
    parent, total, expanded = (_compiled(_search) if compiled else _search)(
        free, cost_p, cost is not None, wp, ps, pg, heuristic, grid.resolution, corner_cutting
    )
    seconds = time.perf_counter() - t0
    if not np.isfinite(total):
        empty.status = Status.UNREACHABLE
        empty.reason = "no collision-free path connects start and goal"
        empty.expanded, empty.seconds = int(expanded), seconds
        return empty
    cells = [pg]
    while cells[-1] != ps:
        cells.append(int(parent[cells[-1]]))
    idx = np.array(cells[::-1], dtype=np.int64)
    rc = np.stack([idx // wp - 1, idx % wp - 1], axis=1)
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
