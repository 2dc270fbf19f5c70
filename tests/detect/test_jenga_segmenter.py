"""The bundled Jenga block segmenter (``jenga-blocks``, trained by ``robopercept train`` on
rendered towers) on a fixed test set it never saw: 20 rendered 640x480 towers of dataset seed
300 (its training set was seed 100, its validation set seed 200)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robopercept.detect.factory import make_detector
from robopercept.eval.coco import evaluate_coco
from robopercept.io.labels.rle import rle_encode
from robopercept.models import BUNDLED
from robopercept.sim.datasets.coco import write_dataset

pytest.importorskip("onnxruntime")
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def val(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("jtest") / "t", 20, seed=300, workers=2)


def _evaluate(name: str, val: Path) -> tuple[dict, list, dict]:
    import cv2

    seg = make_detector(name)
    gt = json.loads(val.read_text())
    results = []
    for im in gt["images"]:
        d = seg(cv2.imread(str(val.parent / "images" / im["file_name"])))
        assert d.mask is not None and d.mask.shape[1:] == (480, 640)
        for m, s in zip(d.mask, d.score, strict=True):
            results.append(
                {
                    "image_id": im["id"],
                    "category_id": 1,
                    "score": float(s),
                    "segmentation": rle_encode(m),
                }
            )
    return evaluate_coco(gt, results, "segm").stats, results, gt


def test_bundled_segmenter_on_the_fixed_validation_set(val: Path) -> None:
    e, results, gt = _evaluate("jenga-blocks", val)
    # the int8 model, measured: mask AP 0.452, AP50 0.710, AP75 0.523 (models/README.md)
    assert e["AP"] >= 0.43 and e["AP50"] >= 0.69 and e["AP75"] >= 0.50
    # its float original: 0.449 / 0.710 / 0.517; quantisation costs nothing measurable
    f, _, _ = _evaluate("jenga-blocks-fp32", val)
    assert f["AP"] >= 0.42 and f["AP50"] >= 0.68 and f["AP75"] >= 0.48
    assert abs(e["AP"] - f["AP"]) <= 0.01
    n_pred = len(results) / len(gt["images"])
    n_gt = len(gt["annotations"]) / len(gt["images"])
    assert 0.7 * n_gt < n_pred < 1.3 * n_gt
    assert "jenga-blocks" in BUNDLED and "jenga-blocks-fp32" in BUNDLED
