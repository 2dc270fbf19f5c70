import json

import cv2
import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.core.errors import InvalidInputError, ModelFileError
from robopercept.detect.person import HaarDetector, HogPersonDetector
from robopercept.detect.window import WindowDetector
from robopercept.eval.detection import average_precision, match_detections
from robopercept.io.cmp_facade import read_cmp_boxes


def test_average_precision_hand_computed():
    gt = np.array([[0, 0, 10, 10], [20, 20, 30, 30]], float)
    det = np.array([[0, 0, 10, 10], [50, 50, 60, 60], [20, 20, 30, 31]], float)
    tp, _ = match_detections(det, np.array([0.9, 0.8, 0.7]), gt)
    assert tp.tolist() == [True, False, True]
    r = average_precision([(det, np.array([0.9, 0.8, 0.7]), gt, None)])
    # PR points: (0.5, 1), (0.5, 0.5), (1, 2/3) -> AP = 0.5 * 1 + 0.5 * 2/3
    assert r["ap"] == pytest.approx(0.5 + 0.5 * 2 / 3) and r["recall"] == 1.0
    crowd = average_precision(
        [(det[1:2], np.array([0.8]), np.array([[50, 50, 60, 60.0]]), np.array([True]))]
    )
    assert crowd["num_gt"] == 0 or crowd["num_det"] == 0


def test_coco_person_ap_hog_haar():
    d = need_dataset("coco_person_subset")
    js = json.loads((d / "instances_person_subset.json").read_text())
    gt: dict[int, list] = {}
    for a in js["annotations"]:
        if a["category_id"] == 1:
            x, y, w, h = a["bbox"]
            gt.setdefault(a["image_id"], []).append((x, y, x + w, y + h, a["iscrowd"]))
    res = {}
    for name, det in (
        ("hog", HogPersonDetector(upscale=2.0, hit_threshold=-0.5)),
        ("haar", HaarDetector("fullbody")),
    ):
        per, proceed = [], 0
        for im in js["images"]:
            img = cv2.imread(str(d / "images" / im["file_name"]))
            dd = det.detect(img)
            g = np.array(gt.get(im["id"], []), float).reshape(-1, 5)
            per.append((dd.xyxy, dd.score, g[:, :4], g[:, 4] > 0))
            proceed += int(np.any(dd.score >= 0.6))
        res[name] = (average_precision(per), proceed / len(js["images"]))
    print({k: (round(v[0]["ap"], 4), round(v[0]["recall"], 3), v[1]) for k, v in res.items()})
    # classical detectors on COCO's varied people are weak: these are the levels reached
    assert res["hog"][0]["ap"] >= 0.003 and res["hog"][0]["recall"] >= 0.03 and res["hog"][1] >= 0.4
    assert res["haar"][0]["ap"] >= 0.002 and res["haar"][1] >= 0.25


def test_cmp_facade_windows():
    d = need_dataset("cmp_facade") / "base"
    det = WindowDetector()
    tp = nd = ng = 0
    for f in sorted(d.glob("*.jpg")):
        img = cv2.imread(str(f))
        g = read_cmp_boxes(f.with_suffix(".xml"), (img.shape[1], img.shape[0]))
        dd = det.detect(img)
        t, _ = match_detections(dd.xyxy, dd.score, g, 0.5)
        tp, nd, ng = tp + int(t.sum()), nd + len(dd), ng + len(g)
    precision, recall = tp / max(nd, 1), tp / ng
    print({"precision": round(precision, 3), "recall": round(recall, 3), "windows": ng})
    assert ng == 974
    assert precision >= 0.24 and recall >= 0.06  # measured 0.258 / 0.062: see docs/accuracy.md


def test_bad_inputs(tmp_path):
    with pytest.raises(ModelFileError, match="not found"):
        HaarDetector(path=str(tmp_path / "missing.xml")).detect(np.zeros((100, 100, 3), np.uint8))
    bad = tmp_path / "bad.xml"
    bad.write_text("<opencv_storage></opencv_storage>")
    with pytest.raises(ModelFileError, match="not a valid Haar cascade"):
        HaarDetector(path=str(bad)).detect(np.zeros((100, 100, 3), np.uint8))
    with pytest.raises(InvalidInputError, match="too small"):
        HogPersonDetector().detect(np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(InvalidInputError, match="uint8"):
        WindowDetector().detect(np.zeros((100, 100), np.float32))
    with pytest.raises(InvalidInputError, match="kind"):
        HaarDetector("cat").detect(np.zeros((100, 100, 3), np.uint8))
    assert len(WindowDetector().detect(np.full((100, 100, 3), 128, np.uint8))) == 0
