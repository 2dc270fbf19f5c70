"""Frontiers of a partly observed map and the goals chosen among them."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.errors import InvalidInputError
from robopercept.geometry import SE2
from robopercept.plan import PlanningGrid
from robopercept.plan.explore import find_frontiers, frontier_goals
from robopercept.types import GridMap


def _room():
    """A 5 x 4 m room (walls), its left 2 m observed free, the rest unknown; a closed nook."""
    lo = np.zeros((80, 100))  # 0.05 m cells, unknown
    lo[:, :40] = -3.0  # observed free, x < 2 m
    lo[0, :40] = lo[-1, :40] = 3.0  # walls seen along y = 0 and y = 4
    lo[:, 0] = 3.0  # the wall at x = 0
    return GridMap(SE2(), 0.05, log_odds=lo)


def test_frontier_is_the_free_edge_towards_the_unknown():
    fr = find_frontiers(_room(), min_size=0.3)
    assert len(fr) == 1
    f = fr[0]
    np.testing.assert_array_equal(np.unique(f.cells[:, 1]), [39])  # the last free column
    assert 3.6 < f.size_m < 4.0  # 78 interior cells x 5 cm
    np.testing.assert_allclose(f.centroid, [1.975, 2.0], atol=0.03)
    g = _room()
    g.log_odds[:, 40:] = -3.0  # all observed: no frontier
    g.log_odds[:, -1] = 3.0
    assert find_frontiers(g) == []
    small = _room()
    small.log_odds[:, 39] = 3.0  # a wall closes the free part off: no free cell touches unknown
    assert find_frontiers(small) == []


def test_goals_are_free_cspace_cells_nearest_each_frontier():
    g = _room()
    pg = PlanningGrid.from_gridmap(g, robot_radius=0.25)
    goals = frontier_goals(find_frontiers(g), pg, np.array([0.5, 2.0]))
    assert len(goals) == 1
    xy, _f = goals[0]
    rc, inside = pg.world_to_cell(xy[None])
    assert inside[0] and not pg.blocked[rc[0, 0], rc[0, 1]]
    assert np.linalg.norm(xy - [1.975, 2.0]) < 0.4  # inflation keeps it back from the unknown
    # a frontier out of reach of every free cell is no goal
    assert frontier_goals(find_frontiers(g), pg, np.array([0.5, 2.0]), reach=0.05) == []


def test_bad_map():
    with pytest.raises(InvalidInputError, match="occupancy"):
        find_frontiers(GridMap(SE2(), 0.05, hits=np.zeros((4, 4)), misses=np.zeros((4, 4))))
