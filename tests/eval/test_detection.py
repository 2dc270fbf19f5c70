"""Per-class detection counts: matching within a class, ignore regions of class -1."""

from __future__ import annotations

import numpy as np

from robopercept.eval.detection import class_counts


def test_class_counts_hand_computed():
    gt = np.array([[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 50, 10], [60, 0, 70, 10]], float)
    gc = np.array([0, 1, 0, -1])  # the last is an ignore region (a landmark)
    gi = np.array([False, False, True, True])  # the third is a too-small product
    det = np.array(
        [
            [0, 0, 10, 10],  # TP class 0
            [20, 0, 30, 10],  # class 0 on a class-1 box: FP (no cross-class matching)
            [21, 0, 30, 10],  # TP class 1
            [40, 0, 50, 10],  # on the ignored class-0 box: neither
            [60, 0, 70, 10],  # on the landmark: neither
            [80, 0, 90, 10],  # nothing there: FP class 1
        ],
        float,
    )
    dc = np.array([0, 0, 1, 0, 1, 1])
    cc = class_counts([(det, np.ones(6), dc, gt, gc, gi)], 2)
    np.testing.assert_array_equal(cc.tp, [1, 1])
    np.testing.assert_array_equal(cc.fp, [1, 1])
    np.testing.assert_array_equal(cc.n_gt, [1, 1])
    np.testing.assert_allclose(cc.precision, [0.5, 0.5])
    np.testing.assert_allclose(cc.recall, [1.0, 1.0])
    np.testing.assert_allclose(cc.f1, [2 / 3, 2 / 3])
    np.testing.assert_array_equal(cc.matched[0], [True, True, False, False])


def test_empty_classes_are_nan_not_zero():
    cc = class_counts(
        [
            (
                np.zeros((0, 4)),
                np.zeros(0),
                np.zeros(0, int),
                np.zeros((0, 4)),
                np.zeros(0, int),
                None,
            )
        ],
        3,
    )
    assert np.isnan(cc.precision).all() and np.isnan(cc.recall).all() and np.isnan(cc.f1).all()
