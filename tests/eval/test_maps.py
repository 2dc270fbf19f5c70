"""compare_maps: a map without walls "agrees" on most cells but fails precision/recall."""

import numpy as np
import pytest

from robopercept.core.errors import ShapeError
from robopercept.eval.maps import compare_maps
from robopercept.geometry import SE2
from robopercept.types import GridMap


def _room(shift: int = 0, walls: bool = True) -> GridMap:
    g = GridMap.zeros(10.0, 10.0, 0.25, origin=SE2(0, 0, 0), reflection=True)
    g.misses[:] = 5.0
    if walls:
        for r in (5 + shift, 34 + shift):
            g.hits[r, 5:35] = 10.0
            g.misses[r, 5:35] = 1.0
    return g


def test_identical_maps_score_one_and_a_wall_less_map_fails():
    ref = _room()
    same = compare_maps(ref, _room())
    assert same["occupied_precision"] == same["occupied_recall"] == 1.0
    assert same["probability_correlation"] == pytest.approx(1.0)
    empty = compare_maps(_room(walls=False), ref)
    assert empty["cell_agreement"] > 0.95  # the lenient metric passes a map with no walls
    assert np.isnan(empty["occupied_precision"]) and empty["occupied_recall"] == 0.0
    assert empty["occupied_f1"] == 0.0


def test_tolerance_is_one_cell():
    ref = _room()
    one = compare_maps(_room(shift=1), ref, tolerance=1)
    assert one["occupied_precision"] == one["occupied_recall"] == 1.0
    three = compare_maps(_room(shift=3), ref, tolerance=1)
    assert three["occupied_precision"] == three["occupied_recall"] == 0.0
    assert three["probability_correlation"] < 0.1


def test_shapes_must_match():
    with pytest.raises(ShapeError, match="geometry"):
        compare_maps(_room(), GridMap.zeros(5.0, 5.0, 0.25, reflection=True))
