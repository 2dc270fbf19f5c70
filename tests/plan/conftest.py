"""Shared planning worlds: the store (grid c-space and its true geometry), the real Intel map."""

from __future__ import annotations

import pytest

from robopercept.plan import DiscWorld, PlanningGrid
from robopercept.sim.world import load_scenario


@pytest.fixture(scope="module")
def store() -> tuple[PlanningGrid, DiscWorld]:
    """The store's truth grid inflated for a 0.25 m robot, and its exact primitive geometry."""
    world = load_scenario("store")
    segs, _, _ = world.obstacles()
    truth = DiscWorld(
        segs, world.circles()[0], world.extent(), robot_radius=0.25, inside=world.inside_solid
    )
    return PlanningGrid.from_gridmap(world.occupancy(0.05), robot_radius=0.25), truth


@pytest.fixture(scope="module")
def intel():
    """Our occupancy grid (0.1 m) of the corrected Intel log for a 0.2 m robot, and its poses."""
    from tests.conftest import need_dataset

    from robopercept.io.carmen import read_carmen
    from robopercept.mapping.occupancy import occupancy_grid

    log = read_carmen(need_dataset("laser_logs") / "intel-corrected.log.gz")
    gm = occupancy_grid(
        log.laser_poses, log.ranges, log.angles, max_range=log.max_range, resolution=0.1
    )
    return PlanningGrid.from_gridmap(gm, robot_radius=0.2), log.laser_poses[:, :2]
