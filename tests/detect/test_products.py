"""ProductDetector and label-map blobs; the HSV-threshold classifier it is compared with."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.detect.products import ProductDetector, label_map_blobs
from robopercept.errors import InvalidInputError
from robopercept.vision.color import HsvClassifier


def test_label_map_blobs_boxes_classes_masks():
    lab = np.zeros((60, 80), np.uint8)
    lab[5:25, 10:40] = 1
    lab[30:50, 10:30] = 2
    lab[30:50, 50:70] = 2
    lab[0:3, 70:73] = 1  # 9 px: below min_area
    d = label_map_blobs(lab, 2, min_area=50)
    assert len(d) == 3
    order = np.lexsort((d.xyxy[:, 0], d.class_id))
    np.testing.assert_array_equal(d.class_id[order], [0, 1, 1])
    np.testing.assert_array_equal(d.xyxy[order[0]], [10, 5, 40, 25])
    assert d.mask.shape == (3, 60, 80) and d.mask[order[0]].sum() == 600
    np.testing.assert_allclose(d.score, 1.0)  # solid rectangles fill their boxes
    e = label_map_blobs(np.zeros((8, 8), np.uint8), 3)
    assert len(e) == 0 and e.mask.shape == (0, 8, 8)
    with pytest.raises(InvalidInputError, match="label map"):
        label_map_blobs(np.zeros((2, 3, 3)), 1)


def _img():
    img = np.full((60, 80, 3), 110, np.uint8)
    img[5:25, 10:40] = (20, 20, 200)  # red (BGR)
    img[30:50, 40:70] = (30, 170, 40)  # green
    return img


def test_hsv_classifier_and_detector_with_red_wrap_around():
    rng = np.random.default_rng(0)
    red = np.array([(20, 20, 200)] * 200) + rng.integers(-3, 4, (200, 3))
    red[::2, 0] += 15  # BGR (35, 20, 200): hue just below 180 -> the range must wrap through 0
    green = np.array([(30, 170, 40)] * 200) + rng.integers(-3, 4, (200, 3))
    grey = np.full((300, 3), 110) + rng.integers(-3, 4, (300, 3))
    x = np.clip(np.r_[red, green, grey], 0, 255).astype(np.uint8)
    y = np.r_[np.ones(200), np.full(200, 2), np.zeros(300)].astype(np.int64)
    clf = HsvClassifier().fit(x, y)
    assert clf.ranges_[1].wraps
    det = ProductDetector(clf, ["red", "green"], min_area=50)
    d = det(_img())
    assert sorted(d.data["class_name"]) == ["green", "red"]
    assert len(det(np.full((60, 80, 3), 110, np.uint8))) == 0
    with pytest.raises(InvalidInputError, match="BGR"):
        det(np.zeros((60, 80), np.uint8))
    with pytest.raises(InvalidInputError, match="background"):
        HsvClassifier().fit(x[:5], np.zeros(5, np.int64))
    with pytest.raises(InvalidInputError, match="fit"):
        HsvClassifier().predict_image(_img())


def test_detector_needs_a_classifier_and_classes():
    with pytest.raises(InvalidInputError, match="predict_image"):
        ProductDetector(object(), ["red"])
    with pytest.raises(InvalidInputError, match="classes"):
        ProductDetector(HsvClassifier(), [])
