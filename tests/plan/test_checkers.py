"""Collision checkers: compiled and numpy clearance agree; sampled segment checks are true
lower bounds of the continuous clearance; exact distances for the primitive world."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE2
from robopercept.plan import DiscWorld, PlanningGrid, PointChecker, segments_clearance


@pytest.fixture(scope="module")
def grid() -> PlanningGrid:
    rng = np.random.default_rng(0)
    occ = rng.random((80, 120)) < 0.05
    return PlanningGrid(occ, 0.05, SE2(-1.0, 2.0, 0.4), robot_radius=0.1)


def test_compiled_and_numpy_grid_clearance_agree(grid):
    rng = np.random.default_rng(1)
    q = rng.uniform(grid.bounds[:, 0] - 0.5, grid.bounds[:, 1] + 0.5, size=(20000, 2))
    fast = grid.clearance(q)
    grid._numba = False
    try:
        slow = grid.clearance(q)
    finally:
        grid._numba = True
    assert np.allclose(fast, slow, rtol=0, atol=1e-12)  # same arithmetic up to BLAS rounding
    assert (fast == -1).any() and (fast > 0).any()
    # at cell centres the interpolation returns the cell's own distance
    rc = np.array([[10, 20], [40, 60], [79, 119]])
    assert np.allclose(
        grid.clearance(grid.cell_to_world(rc)), grid.distance[rc[:, 0], rc[:, 1]] - 0.1
    )


@pytest.mark.parametrize("which", ["grid", "disc"])
def test_segment_clearance_bounds_the_dense_minimum(grid, which):
    checker = grid
    if which == "disc":
        rng = np.random.default_rng(2)
        segs = np.concatenate([rng.uniform(0, 5, (15, 2)), rng.uniform(0, 5, (15, 2))], 1)
        checker = DiscWorld(
            segs, np.array([[2.5, 2.5, 0.3]]), [[0, 5], [0, 5]], robot_radius=0.1, step=0.05
        )
    rng = np.random.default_rng(3)
    lo, hi = checker.bounds[:, 0], checker.bounds[:, 1]
    a = rng.uniform(lo, hi, (300, 2))
    b = rng.uniform(lo, hi, (300, 2))
    bound = segments_clearance(checker, a, b)
    t = np.linspace(0, 1, 2001)
    dense = np.array(
        [checker.clearance(p + t[:, None] * (q - p)).min() for p, q in zip(a, b, strict=True)]
    )
    assert np.all(bound <= dense + 1e-12)
    # and it is tight: within the Lipschitz allowance of one sample spacing
    assert np.all(dense - bound <= checker.lipschitz * checker.step + 1e-9)
    single = np.array(
        [segments_clearance(checker, a[i : i + 1], b[i : i + 1])[0] for i in range(20)]
    )
    assert np.allclose(single, bound[:20])


def test_disc_world_distances_are_exact():
    w = DiscWorld([[0, 0, 4, 0]], [[2, 3, 0.5]], [[-1, 5], [-1, 5]], robot_radius=0.2)
    q = np.array([[2.0, 1.0], [5.0, 0.0], [2.0, 2.0], [2.0, 2.6], [6.0, 0.0]])
    assert np.allclose(w.clearance(q), [0.8, 0.8, 0.3, -0.3, -1.0])


def test_checker_validation():
    with pytest.raises(InvalidInputError, match="bounds"):
        PointChecker(lambda q: np.ones(len(q), bool), [[1.0, 0.0]])
    with pytest.raises(InvalidInputError, match="robot_radius"):
        PlanningGrid(np.zeros((3, 3), bool), 0.1, SE2(), robot_radius=-1.0)
    pc = PointChecker(lambda q: q[:, 0] > 0, [[-1.0, 1.0], [-1.0, 1.0]])
    assert pc.clearance(np.array([[0.5, 0.0], [-0.5, 0.0], [2.0, 0.0]])).tolist() == [
        0.0,
        -1.0,
        -1.0,
    ]
