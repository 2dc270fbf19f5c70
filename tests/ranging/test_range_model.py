import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.ranging.features import edge_features, hsv_columns, step_row
from robopercept.ranging.model import RangeModel
from robopercept.sim.range_dataset import make_range_dataset, vary_world
from robopercept.sim.world import load_scenario


@pytest.fixture(scope="module")
def split():
    office = load_scenario("office")
    train = make_range_dataset(office, 24, seed=0)
    test = make_range_dataset(
        vary_world(office, seed=1), 8, seed=5
    )  # moved furniture, other lighting
    return train, test


def _coverage(model, test):
    pred = [model.predict(p, test.bearing) for p in test.panoramas]
    mu = np.concatenate([s.range for s in pred])
    var = np.concatenate([s.range_var for s in pred])
    e = mu - np.minimum(test.ranges.ravel(), 10.0)
    return float(np.mean(np.abs(e) <= 1.96 * np.sqrt(var)))


def test_held_out_worlds_calibrate_the_variance(split):
    """Leave-one-world-out calibration: the held-out variants set the variance scale so that
    95 % intervals cover 90-98 % on another changed scene. (Accuracy and coverage over seeds 0-9
    are asserted by the sweep in tests/pipelines/test_ranging_sweep.py.)"""
    train, test = split
    office = load_scenario("office")
    extra = [make_range_dataset(vary_world(office, seed=100 + k), 6, seed=200 + k) for k in (0, 1)]
    panos = train.panoramas + [p for d in extra for p in d.panoramas]
    ranges = np.concatenate([train.ranges, *(d.ranges for d in extra)])
    groups = np.repeat([-1, 0, 1], [len(train.panoramas), 6, 6])
    model = RangeModel("pca", max_train=400).fit(panos, np.minimum(ranges, 10.0), groups=groups)
    calibrated = _coverage(model, test)
    scale, model.var_scale_ = model.var_scale_, 1.0
    raw = _coverage(model, test)
    print({"scale": round(scale, 3), "raw": round(raw, 3), "calibrated": round(calibrated, 3)})
    assert 0.9 <= calibrated <= 0.98 and 0.25 < scale < 100  # measured 0.96, 1.70 (raw 0.94)
    assert raw < calibrated  # the held-out worlds' errors are larger than the GP expects
    with pytest.raises(InvalidInputError, match="groups"):
        RangeModel("pca").fit(panos, ranges, groups=[0, 1])


def test_features_shapes_and_errors():
    pano = np.zeros((160, 360, 3), np.uint8)
    pano[100:] = (40, 80, 160)  # "floor" from row 100 down
    assert np.all(step_row(pano, 80) == 100)
    assert edge_features(pano).shape == (360, 7) and hsv_columns(pano, rows=16).shape == (360, 48)
    with pytest.raises(InvalidInputError, match="BGR"):
        hsv_columns(np.zeros((10, 10), np.uint8))
    with pytest.raises(InvalidInputError, match="features"):
        RangeModel("sift")


def test_edge_features_refuse_a_tiny_panorama():
    import numpy as np
    import pytest

    from robopercept.errors import InvalidInputError
    from robopercept.ranging.features import edge_features

    with pytest.raises(InvalidInputError, match="at least 3x8"):
        edge_features(np.zeros((1, 1, 3), np.uint8))
