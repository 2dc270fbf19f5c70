"""Shortcutting and corner rounding: shorter, still collision-free, curvature bounded."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry import SE2
from robopercept.plan import PlanningGrid, astar, clearance_cost
from robopercept.plan.smoothing import path_length, shortcut, smooth_path


@pytest.fixture(scope="module")
def rooms() -> PlanningGrid:
    occ = np.zeros((100, 140), bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    occ[:70, 45:50] = True  # two walls with gaps: an S-shaped route
    occ[30:, 90:95] = True
    return PlanningGrid(occ, 0.05, SE2(), robot_radius=0.2)


def test_shortcut_then_round_corners(rooms):
    p = astar(rooms, (0.5, 0.5), (6.5, 4.5), cost=clearance_cost(rooms, weight=1.0, scale=0.3))
    sc = shortcut(rooms, p.xy, margin=0.05)
    assert len(sc) <= 8 < 100 < len(p.xy)
    assert path_length(sc) < p.length
    sm = smooth_path(rooms, sc, min_turn_radius=0.3, max_radius=1.0, step=0.02)
    assert sm.status == Status.OK and np.all(sm.radius[sm.radius > 0] >= 0.3)
    assert np.abs(sm.curvature).max() <= 1 / 0.3 + 1e-9
    assert sm.min_clearance >= 0
    # dense re-check at 5 mm and heading continuity (no kinks along the rounded path)
    fine = np.concatenate(
        [np.linspace(a, b, 5)[:-1] for a, b in zip(sm.xy[:-1], sm.xy[1:], strict=True)]
    )
    assert rooms.clearance(fine).min() >= 0
    turn = np.abs(np.angle(np.exp(1j * np.diff(sm.heading[:-1]))))
    assert turn.max() <= 0.02 / 0.3 + 1e-6  # step / radius
    assert path_length(sm.xy) <= path_length(sc) + 1e-9
    assert np.allclose(sm.xy[0], (0.5, 0.5)) and np.allclose(sm.xy[-1], (6.5, 4.5))


def test_corner_that_cannot_be_rounded_is_reported(rooms):
    # a hairpin with 10 cm legs cannot hold a 1 m turn radius
    sm = smooth_path(rooms, [(1.0, 1.0), (1.1, 1.0), (1.1, 1.1)], min_turn_radius=1.0)
    assert sm.status == Status.QUESTIONABLE and sm.radius[0] == 0.0
    with pytest.raises(InvalidInputError, match="vertices"):
        smooth_path(rooms, [(1.0, 1.0)])
    with pytest.raises(InvalidInputError, match="path"):
        shortcut(rooms, np.zeros((0, 2)))
