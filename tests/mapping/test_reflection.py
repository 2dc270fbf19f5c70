import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE2
from robopercept.mapping import integrate_beams
from robopercept.ranging.model import RangeModel
from robopercept.sim.range_dataset import make_range_dataset, vary_world
from robopercept.sim.world import load_scenario
from robopercept.types import GridMap, RangeScan


def test_counting_model_on_a_known_beam():
    g = GridMap.zeros(4.0, 1.0, 0.1, origin=SE2(0, -0.5, 0), reflection=True)
    scan = RangeScan([0.0], [2.05], [1e-8])
    integrate_beams(g, np.array([0.0, 0.0, 0.0]), scan)
    row = g.hits.shape[0] // 2
    p = g.probability()[row]
    assert p[20] > 0.99  # the cell at 2.0-2.1 m reflects
    assert (
        np.all(p[:19] < 0.01) and g.hits[row, 20] > 0.98
    )  # min sigma 0.02 m spreads a little mass
    assert g.misses[row, 21] < 0.02 and g.misses[row, 19] > 0.98
    with pytest.raises(InvalidInputError, match="reflection"):
        integrate_beams(GridMap.zeros(1, 1, 0.1), np.zeros(3), scan)


def test_map_from_predicted_ranges_agrees_with_laser_map():
    office = load_scenario("office")
    train = make_range_dataset(office, 24, seed=0)
    test = make_range_dataset(vary_world(office, seed=1), 10, seed=7)
    model = RangeModel("pca", max_train=600).fit(train.panoramas, np.minimum(train.ranges, 10.0))
    pred_map = GridMap.zeros(20.5, 15.5, 0.25, origin=SE2(-0.25, -0.25, 0), reflection=True)
    laser_map = GridMap.zeros(20.5, 15.5, 0.25, origin=SE2(-0.25, -0.25, 0), reflection=True)
    for pose, pano, true in zip(test.poses, test.panoramas, test.ranges, strict=True):
        integrate_beams(pred_map, pose, model.predict(pano, test.bearing), max_range=10.0)
        integrate_beams(
            laser_map,
            pose,
            RangeScan(test.bearing, np.minimum(true, 10.0), np.full(len(true), 1e-4)),
            max_range=10.0,
        )
    seen = ((pred_map.hits + pred_map.misses) > 1.0) & ((laser_map.hits + laser_map.misses) > 1.0)
    agree = np.mean((pred_map.probability()[seen] > 0.5) == (laser_map.probability()[seen] > 0.5))
    print({"cells": int(seen.sum()), "agreement": round(float(agree), 3)})
    assert seen.sum() > 500 and agree >= 0.90
