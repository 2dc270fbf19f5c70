"""Online scan-to-map mapping on the simulated store: drift along the scripted tour at two
seeds, the map against the truth, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.core.rng import make_rng
from robopercept.errors import InvalidInputError
from robopercept.eval.maps import compare_maps
from robopercept.mapping.online import OnlineMapper
from robopercept.pipelines.shop import _Robot
from robopercept.sim.world import load_scenario


def _drive(seed: int, **kw):
    world = load_scenario("store")
    robot = _Robot(world, np.array(world.robot.start, float), make_rng(seed))
    ext = world.extent() + np.array([[-0.5, 0.5], [-0.5, 0.5]])
    m = OnlineMapper((ext[0, 0], ext[1, 0], ext[0, 1], ext[1, 1]), robot.pose, max_range=8.0, **kw)
    robot.loc = m
    scan, _ = robot.laser.scan(robot.pose, world, robot.rng, table=robot.table)
    m.update(scan.range, scan.bearing)
    path = np.vstack([robot.pose[:2], world.robot.waypoints])  # the store's 75 m tour
    err = []
    for k in range(1, len(path)):
        robot.follow(path[k - 1 : k + 1], max_s=60)
        err.append(float(np.hypot(*(robot.est[:2] - robot.pose[:2]))))
    return world, m, np.array(err)


@pytest.mark.parametrize("seed", [0, 1])
def test_tour_of_the_store_stays_within_centimetres_and_maps_it(seed):
    world, m, err = _drive(seed)
    # measured: worst waypoint error 0.008 m at seed 0 (odometry alone: 0.065 m); matching to
    # occupied cell centres drifted 2.5 m over the same tour, a 2 cm likelihood field 0.12 m
    assert err.max() < 0.03, err
    assert m.matched > 0.95 * m.scans
    cmp = compare_maps(m.grid, world.occupancy(0.05, margin=0.5), tolerance=1)
    # every wall cell it marks is a wall (precision 1.000 measured); recall 0.60 measured: the
    # scripted tour's map misses truth wall cells it saw (the exploration run's map: 0.99)
    assert cmp["occupied_precision"] > 0.95 and cmp["occupied_recall"] > 0.5, cmp


def test_bad_input():
    with pytest.raises(InvalidInputError, match="bounds"):
        OnlineMapper((0, 0, -1, 5), np.zeros(3), max_range=8.0)
    with pytest.raises(InvalidInputError, match="initial"):
        OnlineMapper((0, 0, 5, 5), np.array([0.0, np.nan, 0.0]), max_range=8.0)
    m = OnlineMapper((0, 0, 5, 5), np.array([1.0, 1.0, 0.0]), max_range=8.0)
    with pytest.raises(InvalidInputError, match="ranges and angles"):
        m.update(np.ones(10), np.zeros(9))
