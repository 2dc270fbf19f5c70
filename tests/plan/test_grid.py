"""A* / Dijkstra on grids: optimal against an independent graph search, never in inflated cells."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra as csgraph_dijkstra

from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry import SE2
from robopercept.plan import PlanningGrid, astar, clearance_cost, dijkstra


def _graph_cost(grid: PlanningGrid, cost: np.ndarray, s_rc, g_rc) -> float:
    """Shortest cost by scipy's Dijkstra on the same 8-connected graph (no corner cutting)."""
    w = grid.shape[1]
    d = csgraph_dijkstra(_graph(grid, cost), indices=s_rc[0] * w + s_rc[1])
    return float(d[g_rc[0] * w + g_rc[1]])


def _graph(grid: PlanningGrid, cost: np.ndarray):
    h, w = grid.shape
    free = ~grid.blocked
    rows, cols, wts = [], [], []
    r, c = np.mgrid[0:h, 0:w]
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)):
        nr, nc = r + dr, c + dc
        ok = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
        ok &= free & free[np.clip(nr, 0, h - 1), np.clip(nc, 0, w - 1)]
        if dr and dc:
            ok &= free[np.clip(r + dr, 0, h - 1), c] & free[r, np.clip(c + dc, 0, w - 1)]
        step = np.hypot(dr, dc) * grid.resolution
        rows.append((r * w + c)[ok])
        cols.append((nr * w + nc)[ok])
        wts.append(step * (1 + cost[nr[ok], nc[ok]]))
    return coo_matrix(
        (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w)
    ).tocsr()


def _random_grid(seed: int, shape=(60, 80), density=0.3) -> PlanningGrid:
    rng = np.random.default_rng(seed)
    occ = rng.random(shape) < density
    occ[:2, :2] = occ[-2:, -2:] = False
    return PlanningGrid(occ, 0.1, SE2(1.0, -2.0, 0.3))


@pytest.mark.parametrize("seed", range(6))
def test_astar_and_dijkstra_costs_equal_scipy_csgraph(seed):
    grid = _random_grid(seed)
    s, g = grid.cell_to_world(np.array([[0, 0], [59, 79]]))
    cost = clearance_cost(grid, weight=2.0, scale=0.2) if seed % 2 else np.zeros(grid.shape)
    ref = _graph_cost(grid, cost, (0, 0), (59, 79))
    a = astar(grid, s, g, cost=cost)
    d = dijkstra(grid, s, g, cost=cost)
    if not np.isfinite(ref):
        assert a.status == d.status == Status.UNREACHABLE
        return
    assert a.ok and d.ok
    assert a.cost == pytest.approx(ref, rel=1e-12)
    assert d.cost == pytest.approx(ref, rel=1e-12)
    assert a.expanded <= d.expanded
    # the path is 8-connected through free cells without corner cutting
    step = np.abs(np.diff(a.rc, axis=0))
    assert np.all(step.max(1) == 1)
    assert not grid.blocked[a.rc[:, 0], a.rc[:, 1]].any()
    diag = np.flatnonzero(step.sum(1) == 2)
    assert not grid.blocked[a.rc[diag, 0], a.rc[diag + 1, 1]].any()
    assert not grid.blocked[a.rc[diag + 1, 0], a.rc[diag, 1]].any()


def test_plain_python_search_equals_compiled():
    grid = _random_grid(3, shape=(30, 40), density=0.25)
    s, g = grid.cell_to_world(np.array([[0, 0], [29, 39]]))
    a = astar(grid, s, g, compiled=True)
    b = astar(grid, s, g, compiled=False)
    assert a.status == b.status
    assert a.cost == pytest.approx(b.cost, rel=1e-12)
    assert a.expanded == b.expanded


@pytest.mark.parametrize(
    ("start", "goal"),
    [((1.0, 1.0), (10.5, 8.5)), ((11.0, 3.2), (1.0, 5.8)), ((6.5, 1.0), (5.5, 8.6))],
)
def test_store_paths_keep_the_robot_clear_of_true_geometry(store, start, goal):
    grid, truth = store
    for cost in (None, clearance_cost(grid, weight=1.0, scale=0.3)):
        p = astar(grid, start, goal, cost=cost)
        assert p.ok, p.reason
        dense = np.concatenate(
            [np.linspace(a, b, 6)[:-1] for a, b in zip(p.xy[:-1], p.xy[1:], strict=True)]
        )
        # the disc of 0.25 m never overlaps a wall, shelf or product (true geometry, not cells)
        assert truth.clearance(dense).min() >= 0.0
        # never longer than 8-connected octile paths around the straight line allow
        assert p.length >= np.linalg.norm(np.subtract(goal, start)) - 1e-9


def test_clearance_cost_keeps_away_from_shelves(store):
    grid, truth = store
    plain = astar(grid, (1.0, 1.0), (10.5, 8.5))
    kept = astar(grid, (1.0, 1.0), (10.5, 8.5), cost=clearance_cost(grid, weight=2.0, scale=0.3))
    assert np.median(truth.clearance(kept.xy)) > np.median(truth.clearance(plain.xy)) + 0.1
    assert kept.length <= 1.15 * plain.length


def test_blocked_and_unreachable_are_statuses_not_errors(store):
    grid, _ = store
    inside_shelf = astar(grid, (6.0, 2.0), (1.0, 1.0))
    assert inside_shelf.status == Status.BLOCKED and "start" in inside_shelf.reason
    off_map = astar(grid, (1.0, 1.0), (50.0, 1.0))
    assert off_map.status == Status.BLOCKED and "outside" in off_map.reason
    occ = np.zeros((20, 20), bool)
    occ[:, 10] = True
    walled = PlanningGrid(occ, 0.1, SE2())
    p = astar(walled, (0.5, 0.5), (1.5, 0.5))
    assert (
        p.status == Status.UNREACHABLE and len(p.xy) == 0 and p.expanded == 200
    )  # the whole left half
    with pytest.raises(InvalidInputError, match="cost"):
        astar(walled, (0.5, 0.5), (0.6, 0.5), cost=-np.ones((20, 20)))
    with pytest.raises(InvalidInputError, match="start"):
        astar(walled, (np.nan, 0.5), (0.6, 0.5))
    with pytest.raises(InvalidInputError, match="bool"):
        PlanningGrid(np.zeros((4, 4)), 0.1, SE2())


@pytest.mark.realdata
def test_astar_optimal_on_the_real_intel_map(intel):
    grid, poses = intel
    rng = np.random.default_rng(0)
    cost = clearance_cost(grid, weight=1.0, scale=0.3)
    graph = _graph(grid, cost)
    w = grid.shape[1]
    for i, j in rng.choice(len(poses), size=(6, 2), replace=False):
        a = astar(grid, poses[i], poses[j], cost=cost)
        assert a.ok, a.reason  # the robot drove there: both ends are known free
        (s_rc, g_rc), _ = grid.world_to_cell(np.stack([poses[i], poses[j]]))
        ref = csgraph_dijkstra(graph, indices=s_rc[0] * w + s_rc[1])[g_rc[0] * w + g_rc[1]]
        assert a.cost == pytest.approx(ref, rel=1e-12)
        assert not grid.blocked[a.rc[:, 0], a.rc[:, 1]].any()
