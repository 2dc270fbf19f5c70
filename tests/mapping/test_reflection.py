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
    """The predicted map's walls are where the laser map's are, and a wrong map (each scan put at
    another image's pose) fails the same metrics: the cell-wise agreement would pass it."""
    from robopercept.eval.maps import compare_maps

    office = load_scenario("office")
    train = make_range_dataset(office, 24, seed=0)
    test = make_range_dataset(vary_world(office, seed=1), 10, seed=7)
    model = RangeModel("pca", max_train=600).fit(train.panoramas, np.minimum(train.ranges, 10.0))
    scans = [model.predict(p, test.bearing) for p in test.panoramas]

    def grid(poses, scans_):
        g = GridMap.zeros(20.5, 15.5, 0.25, origin=SE2(-0.25, -0.25, 0), reflection=True)
        for pose, scan in zip(poses, scans_, strict=True):
            integrate_beams(g, pose, scan, max_range=10.0)
        return g

    laser = grid(
        test.poses,
        [RangeScan(test.bearing, np.minimum(t, 10.0), np.full(len(t), 1e-4)) for t in test.ranges],
    )
    good = compare_maps(grid(test.poses, scans), laser)
    wrong = compare_maps(grid(np.roll(test.poses, 1, axis=0), scans), laser)
    print({"good": good, "wrong": wrong})
    assert good["cells"] > 500
    assert good["occupied_precision"] >= 0.8 and good["probability_correlation"] >= 0.5
    assert wrong["occupied_precision"] <= 0.5 and wrong["probability_correlation"] <= 0.3
    assert wrong["cell_agreement"] >= 0.8  # what the old metric could not tell apart
