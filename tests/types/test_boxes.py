"""Box operations: IoU/GIoU against hand-computed values and brute force, NMS against a
reference greedy loop, format round trips."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robopercept.types.boxes import (
    box_area,
    box_giou,
    box_iou,
    cxcywh_to_xyxy,
    nms,
    xywh_to_xyxy,
    xyxy_to_cxcywh,
    xyxy_to_xywh,
)


def _random_boxes(rng: np.random.Generator, n: int) -> np.ndarray:
    xy = rng.uniform(0, 100, (n, 2))
    return np.column_stack([xy, xy + rng.uniform(1, 40, (n, 2))])


def test_iou_and_giou_by_hand() -> None:
    a = [[0, 0, 10, 10]]
    b = [[5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 10, 10]]
    np.testing.assert_allclose(box_iou(a, b), [[1 / 3, 0.0, 1.0]])
    # disjoint: hull 30x30 = 900, union 200 -> -(700/900)
    np.testing.assert_allclose(box_giou(a, b), [[1 / 3, -700 / 900, 1.0]])
    assert box_iou(np.zeros((0, 4)), b).shape == (0, 3)
    assert box_iou([[1, 1, 1, 1]], [[1, 1, 1, 1]])[0, 0] == 0.0  # empty union: 0, not NaN


def test_iou_equals_a_pixel_count() -> None:
    """Integer boxes: IoU equals the ratio of rasterised pixel counts."""
    rng = np.random.default_rng(0)
    a = np.floor(_random_boxes(rng, 5))
    b = np.floor(_random_boxes(rng, 6))
    grid = np.zeros((200, 200), bool)

    def raster(box: np.ndarray) -> np.ndarray:
        m = grid.copy()
        x1, y1, x2, y2 = box.astype(int)
        m[y1:y2, x1:x2] = True
        return m

    for i in range(5):
        for j in range(6):
            ma, mb = raster(a[i]), raster(b[j])
            want = (ma & mb).sum() / (ma | mb).sum()
            assert abs(box_iou(a[i : i + 1], b[j : j + 1])[0, 0] - want) < 1e-12


def _greedy(xyxy: np.ndarray, score: np.ndarray, thr: float) -> list[int]:
    keep: list[int] = []
    for i in np.argsort(-score, kind="stable"):
        if all(box_iou(xyxy[i : i + 1], xyxy[k : k + 1])[0, 0] <= thr for k in keep):
            keep.append(int(i))
    return keep


@pytest.mark.parametrize("seed", range(5))
def test_nms_equals_the_greedy_definition(seed: int) -> None:
    rng = np.random.default_rng(seed)
    b = _random_boxes(rng, 60)
    s = rng.normal(size=60) * 50  # unnormalised, negative scores too
    assert sorted(nms(b, s, 0.4).tolist()) == sorted(_greedy(b, s, 0.4))
    c = rng.integers(0, 3, 60)
    batched = nms(b, s, 0.4, class_id=c)
    per_class = [
        int(np.flatnonzero(c == k)[i]) for k in range(3) for i in _greedy(b[c == k], s[c == k], 0.4)
    ]
    assert sorted(batched.tolist()) == sorted(per_class)
    assert nms(np.zeros((0, 4)), np.zeros(0)).shape == (0,)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(
        st.tuples(*[st.floats(0, 1000)] * 2, *[st.floats(0.01, 500)] * 2), min_size=1, max_size=8
    )
)
def test_format_round_trips(rows: list[tuple[float, float, float, float]]) -> None:
    xywh = np.array(rows)
    xyxy = xywh_to_xyxy(xywh)
    np.testing.assert_allclose(xyxy_to_xywh(xyxy), xywh, atol=1e-9)
    np.testing.assert_allclose(cxcywh_to_xyxy(xyxy_to_cxcywh(xyxy)), xyxy, atol=1e-9)
    np.testing.assert_allclose(box_area(xyxy), xywh[:, 2] * xywh[:, 3], rtol=1e-9)
