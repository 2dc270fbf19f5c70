import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.ranging.features import edge_features, hsv_columns, step_row
from robopercept.ranging.model import RangeModel, SingleFeatureBaseline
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


def _score(model, test):
    pred = [model.predict(p, test.bearing) for p in test.panoramas]
    mu = np.concatenate([s.range for s in pred])
    var = np.concatenate([s.range_var for s in pred])
    y = np.minimum(test.ranges.ravel(), 10.0)
    e = mu - y
    ok = np.isfinite(e)
    return float(np.sqrt(np.mean(e[ok] ** 2))), float(
        np.mean(np.abs(e[ok]) <= 1.96 * np.sqrt(var[ok]))
    )


def test_gp_range_models_beat_single_feature_baselines(split):
    train, test = split
    ytr = np.minimum(train.ranges, 10.0)
    ftr = np.concatenate([edge_features(p) for p in train.panoramas])
    fte = np.concatenate([edge_features(p) for p in test.panoramas])
    yte = np.minimum(test.ranges.ravel(), 10.0)
    base = []
    for k in range(3):
        b = SingleFeatureBaseline(k).fit(ftr, ytr.ravel())
        base.append(float(np.sqrt(np.nanmean((b.predict(fte) - yte) ** 2))))
    results = {}
    for feats in ("feature", "pca", "lda"):
        # the 4-D Feature-GP at its default training size (1500 columns); the high-dimensional
        # PCA/LDA inputs reach their accuracy with 600
        n = 1500 if feats == "feature" else 600
        model = RangeModel(feats, gbp=True, max_train=n).fit(train.panoramas, ytr)
        results[feats + "+gbp"] = _score(model, test)
        model.gbp = False  # the same first GP without the bearing smoothing
        results[feats] = _score(model, test)
    print(
        {
            "baselines": np.round(base, 3).tolist(),
            **{k: (round(r, 3), round(c, 3)) for k, (r, c) in results.items()},
        }
    )
    for name, (rmse, cov) in results.items():
        assert rmse < min(base), name  # every GP configuration beats every single-feature baseline
        assert 0.90 <= cov <= 0.98, (name, cov)  # calibrated 95 % intervals
    for feats in ("feature", "pca", "lda"):  # +GBP is not worse than without
        assert results[feats + "+gbp"][0] <= results[feats][0] + 1e-9, feats
    assert results["lda"][0] < 0.6 * min(base)
    assert results["feature"][0] <= 0.6 * min(base)  # measured 0.597x (1.195 m vs 2.002 m)
    assert results["feature+gbp"][0] <= 0.56 * min(base)  # measured 0.555x


def test_features_shapes_and_errors():
    pano = np.zeros((160, 360, 3), np.uint8)
    pano[100:] = (40, 80, 160)  # "floor" from row 100 down
    assert np.all(step_row(pano, 80) == 100)
    assert edge_features(pano).shape == (360, 4) and hsv_columns(pano, rows=16).shape == (360, 48)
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
