"""``robopercept recognize``: product recognition in the store under its lighting levels, by
HSV thresholds and the scikit-learn pixel classifiers, scored against rendered truth at two
seeds, through the CLI, and on bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robopercept.cli.main import main
from robopercept.errors import InvalidInputError
from robopercept.pipelines.recognition import run_recognition
from robopercept.sim.products import LIGHTING_LEVELS

# one worker runs the module: its module-scoped run is shared by the accuracy tests
pytestmark = pytest.mark.xdist_group("recognition")

ML = ("logreg", "svm", "knn", "kmeans")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return run_recognition(out=tmp_path_factory.mktemp("rec") / "r", seed=0, train=20, test=40)


def test_every_product_class_found_at_every_lighting_level(run):
    # measured at seeds 0-4 (20 train / 40 test views per level): logistic regression finds
    # every product class with precision and recall 1.000 at all four lighting levels
    res = run.result
    assert res.levels == sorted(LIGHTING_LEVELS, reverse=True)
    for lv in res.levels:
        cc = res.counts[("logreg", lv)]
        assert np.all(cc.n_gt >= 3), cc.n_gt  # every class is really tested at every level
        assert np.nanmin(cc.precision) >= 0.95 and np.nanmin(cc.recall) >= 0.95, (lv, cc)
    assert np.nanmin(res.product_recall["logreg"]) >= 0.95
    for name in ML:  # every ML classifier, pooled over classes, at every level
        for lv in res.levels:
            cc = res.counts[(name, lv)]
            assert cc.tp.sum() / cc.n_gt.sum() >= 0.95, (name, lv)
            assert cc.tp.sum() / (cc.tp.sum() + cc.fp.sum()) >= 0.95, (name, lv)


def test_ml_classifiers_beat_hsv_thresholds_in_the_darkest_light(run):
    res = run.result
    dark = res.levels[-1]
    hsv = float(np.nanmean(res.counts[("hsv", dark)].f1))
    assert hsv < 0.99  # HSV thresholds really lose products in the dark (measured 0.95-0.97)
    for name in ML:
        assert float(np.nanmean(res.counts[(name, dark)].f1)) > hsv, name


def test_products_located_in_3d_from_depth_and_from_floor_rays(run):
    # measured at seeds 0-4: depth median 0.030-0.031 m (1 % depth noise), floor rays median
    # 0.019-0.021 m; fully visible products at 0.5-7 m
    res = run.result
    assert len(res.located) >= 100
    d, f = res.errors("depth"), res.errors("floor")
    assert np.median(d) < 0.05 and np.percentile(d, 90) < 0.10
    assert np.median(f) < 0.04 and np.percentile(f, 90) < 0.20
    near = np.array([r["range_m"] < 2.0 for r in res.located])
    assert np.median(d[near]) < 0.03  # close up (the shopper's grasp range) it is better


def test_outputs_written_and_parse(run):
    out = run.out
    m = json.loads((out / "metrics.json").read_text())
    assert m["logreg_light20_recall_min"] == run.metrics["logreg_light20_recall_min"]
    assert m["meta"]["classes"] == run.result.classes
    rows = (out / "classes.csv").read_text().splitlines()
    assert len(rows) == 1 + len(run.result.classifiers) * 4 * len(run.result.classes)
    prods = (out / "products.csv").read_text().splitlines()
    assert prods[0].split(",")[2:] == run.result.products
    assert len((out / "localization.csv").read_text().splitlines()) == 1 + len(run.result.located)
    for f in ("f1.png", "examples.png", "report.html"):
        assert (out / f).stat().st_size > 1000


def test_cli_as_a_user_another_seed(tmp_path, capsys):
    out = tmp_path / "rec"
    rc = main(
        [
            "recognize",
            "--out",
            str(out),
            "--seed",
            "1",
            "--train",
            "20",
            "--test",
            "30",
            "--classifiers",
            "hsv,logreg",
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "logreg: darkest light" in text and "report:" in text
    m = json.loads((out / "metrics.json").read_text())
    for lv in ("light100", "light60", "light35", "light20"):
        assert m[f"logreg_{lv}_precision_min"] >= 0.95 and m[f"logreg_{lv}_recall_min"] >= 0.95
    assert "svm_fit_s" not in m


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"classifiers": "hsv,cnn"}, "cnn"),
        ({"classifiers": ""}, "empty"),
        ({"train": 0}, "train"),
    ],
)
def test_bad_options_are_clear_errors(tmp_path, kw, needle):
    with pytest.raises(InvalidInputError, match=needle):
        run_recognition(out=tmp_path / "x", **kw)
    assert not (tmp_path / "x").exists()


def test_a_world_without_products_is_an_error(tmp_path):
    w = tmp_path / "w.yaml"
    w.write_text("name: empty\nwalls:\n  - {points: [[0, 0], [5, 0], [5, 5], [0, 0]]}\n")
    with pytest.raises(InvalidInputError, match="product"):
        run_recognition(w, out=tmp_path / "x")
    rc = main(["recognize", str(w), "--out", str(tmp_path / "y"), "--quiet"])
    assert rc == 2
