"""RRT, RRT-Connect and RRT* in 2-D (store map, true geometry re-check) and in an arm's joint
space; smoothing keeps every path collision-free."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.plan import PointChecker, astar, segments_free
from robopercept.plan.arm import panda_arm
from robopercept.plan.sampling import rrt, rrt_connect, rrt_star
from robopercept.plan.smoothing import path_length, shortcut, smooth_path

PAIRS = [((1.0, 1.0), (10.5, 8.5)), ((11.0, 3.2), (1.0, 5.8)), ((3.0, 3.25), (8.5, 6.0))]


def _dense_clear(checker, path: np.ndarray) -> float:
    """Smallest clearance along a polyline sampled every 1 cm."""
    pts = np.concatenate(
        [
            np.linspace(a, b, max(int(np.ceil(np.linalg.norm(b - a) / 0.01)), 1) + 1)
            for a, b in itertools.pairwise(path)
        ]
    )
    return float(checker.clearance(pts).min())


def test_grid_and_true_geometry_agree_within_a_cell(store):
    grid, truth = store
    rng = np.random.default_rng(0)
    xy = truth.bounds[:, 0] + rng.random((5000, 2)) * (truth.bounds[:, 1] - truth.bounds[:, 0])
    cg, ct = grid.clearance(xy), truth.clearance(xy)
    both = (cg > 0) & (ct > 0)
    # the grid is conservative: never more than ~half a cell optimistic, at most 2 cells pessimistic
    # (cell quantisation of the query point, obstacle rasterisation, distance to cell edges)
    assert (cg[both] - ct[both]).max() <= 0.75 * grid.resolution
    assert (ct[both] - cg[both]).max() <= 2 * grid.resolution
    # a point the grid calls free is never inside true geometry
    assert ct[cg >= 0].min() >= -grid.resolution


@pytest.mark.parametrize(("start", "goal"), PAIRS)
def test_rrt_star_smoothed_within_10_percent_of_astar_over_10_seeds(store, start, goal):
    grid, truth = store
    opt = astar(grid, start, goal).length
    ratios = []
    for seed in range(10):
        r = rrt_star(grid, start, goal, max_nodes=1000, seed=seed)
        assert r.ok, r.reason
        assert r.length <= r.meta["first_length"] + 1e-9  # anytime: never worse than first
        sm = smooth_path(grid, shortcut(grid, r.path, margin=0.1), min_turn_radius=0.2)
        assert _dense_clear(grid, sm.xy) >= 0
        assert _dense_clear(truth, sm.xy) >= -0.03  # true geometry: within the grid's cell error
        assert np.abs(sm.curvature).max() <= 1 / 0.2 + 1e-9 or not sm.ok
        ratios.append(sm.length / opt)
    # measured at 1000 nodes: medians 0.966-0.972, worst 1.029 (any-angle beats 8-connected A*)
    assert np.median(ratios) <= 1.10


@pytest.mark.parametrize("planner", [rrt, rrt_connect])
@pytest.mark.parametrize(("start", "goal"), PAIRS)
def test_rrt_and_connect_find_collision_free_paths_every_seed(store, planner, start, goal):
    grid, _truth = store
    lengths = []
    for seed in range(10):
        r = planner(grid, start, goal, seed=seed)
        assert r.ok, r.reason
        assert np.allclose(r.path[0], start) and np.allclose(r.path[-1], goal)
        assert _dense_clear(grid, r.path) >= 0
        sc = shortcut(grid, r.path)
        assert _dense_clear(grid, sc) >= 0 and path_length(sc) <= r.length + 1e-9
        lengths.append(path_length(sc))
    # same seed, same path; different seeds, different trees
    assert np.allclose(
        planner(grid, start, goal, seed=3).path, planner(grid, start, goal, seed=3).path
    )
    assert len(set(np.round(lengths, 6))) > 1


def test_planners_on_the_true_geometry_checker(store):
    _, truth = store
    for planner in (rrt, rrt_connect):
        r = planner(truth, (1.0, 1.0), (10.5, 8.5), seed=0)
        assert r.ok and _dense_clear(truth, r.path) >= 0


def test_blocked_and_unreachable(store):
    grid, _ = store
    for planner in (rrt, rrt_connect, rrt_star):
        b = planner(grid, (6.0, 2.0), (1.0, 1.0))
        assert b.status == Status.BLOCKED and "start" in b.reason and len(b.path) == 0
    walled = PointChecker(lambda q: np.abs(q[:, 0]) > 0.1, np.array([[-1.0, 1.0], [-1.0, 1.0]]))
    for planner in (rrt, rrt_connect, rrt_star):
        u = planner(walled, (-0.5, 0.0), (0.5, 0.0), max_nodes=300)
        assert u.status == Status.UNREACHABLE and len(u.path) == 0
    with pytest.raises(InvalidInputError, match="goal"):
        rrt(grid, (1.0, 1.0), (1.0, 2.0, 3.0))


def test_joint_space_rrt_connect_avoids_a_shelf_with_the_whole_arm():
    arm = panda_arm()
    # a shelf board in front of the arm: x 0.3..0.8, |y| < 0.4, z 0.35..0.45
    lo, hi = np.array([0.3, -0.4, 0.35]), np.array([0.8, 0.4, 0.45])

    def free(q: np.ndarray) -> np.ndarray:
        pts = arm.link_points(q, per_link=8)
        inside = np.all((pts > lo - 0.03) & (pts < hi + 0.03), axis=2)
        return ~inside.any(axis=1)

    checker = PointChecker(free, arm.limits, step=0.03)
    below = np.array([-0.41, 1.67, 1.38, -1.5, 2.85, 0.12, -0.25])  # tool under the board
    above = np.array([0.29, 0.2, -0.01, -1.8, 0.44, 3.63, -0.24])  # tool above it
    assert free(np.stack([below, above])).all()
    assert arm.fk(below)[2, 3] < 0.35 < 0.45 < arm.fk(above)[2, 3]
    assert not segments_free(checker, below[None], above[None])[0]  # straight line hits it
    r = rrt_connect(checker, below, above, step=0.2, seed=0)
    assert r.ok, r.reason
    fine = np.concatenate(
        [
            np.linspace(a, b, int(np.ceil(np.abs(b - a).max() / 0.005)) + 1)
            for a, b in zip(r.path[:-1], r.path[1:], strict=True)
        ]
    )
    assert free(fine).all()
    assert np.all((fine >= arm.limits[:, 0]) & (fine <= arm.limits[:, 1]))
    sc = shortcut(checker, r.path)
    assert len(sc) <= len(r.path) and segments_free(checker, sc[:-1], sc[1:]).all()


@pytest.mark.realdata
def test_rrt_connect_on_the_real_intel_map_every_pair_and_seed(intel):
    grid, poses = intel
    rng = np.random.default_rng(1)
    for i, j in rng.choice(len(poses), size=(6, 2), replace=False):
        opt = astar(grid, poses[i], poses[j]).length
        for seed in range(3):
            r = rrt_connect(grid, poses[i], poses[j], step=1.0, seed=seed)
            assert r.ok, r.reason
            sc = shortcut(grid, r.path)
            assert _dense_clear(grid, sc) >= 0
            assert path_length(sc) >= 0.92 * opt  # any-angle can beat 8-connected by <= 8 %
