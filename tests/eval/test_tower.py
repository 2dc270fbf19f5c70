"""Mask matching for scoring a tower fit made on a segmenter's masks."""

from __future__ import annotations

import numpy as np

from robopercept.eval.tower import match_masks


def test_match_masks_one_to_one_by_iou() -> None:
    truth = np.zeros((20, 30), np.int32)
    truth[2:10, 2:12] = 1
    truth[2:10, 14:28] = 2
    truth[12:18, 2:28] = 3
    pred = np.zeros_like(truth)
    pred[2:10, 3:12] = 7  # truth 1, a column short
    pred[2:10, 14:20] = 4  # half of truth 2: IoU 0.43, below 0.5
    pred[12:18, 2:28] = 2  # truth 3 exactly
    assert match_masks(pred, truth) == {7: 1, 2: 3}
    assert match_masks(pred, truth, min_iou=0.4) == {7: 1, 4: 2, 2: 3}
    assert match_masks(np.zeros_like(truth), truth) == {}
