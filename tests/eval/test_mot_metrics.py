import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.eval.mot import evaluate_mot
from robopercept.io.motchallenge import MotTable, read_mot
from robopercept.testing.peers import table_from_rows as _table
from robopercept.types.boxes import box_iou


def test_hand_computed_id_switch():
    # one object over 4 frames; the tracker changes its id at frame 3 and misses frame 4
    gt = _table([(f, 1, 0, 0, 10, 10) for f in range(1, 5)])
    tr = _table(
        [(1, 7, 0, 0, 10, 10), (2, 7, 0, 0, 10, 10), (3, 8, 0, 0, 10, 10), (3, 9, 50, 50, 60, 60)]
    )
    m = evaluate_mot(gt, tr)
    assert (m["tp"], m["fp"], m["fn"], m["id_switches"]) == (3, 1, 1, 1)
    assert m["mota"] == pytest.approx((3 - 1 - 1) / 4)
    # IDF1: best identity match is gt 1 <-> tracker 7 on 2 frames: IDTP 2, IDFN 2, IDFP 2
    assert m["idf1"] == pytest.approx(2 / (2 + 0.5 * 2 + 0.5 * 2))
    assert m["motp"] == pytest.approx(1.0)


def test_empty_cases():
    gt = _table([(1, 1, 0, 0, 10, 10)])
    m = evaluate_mot(gt, _table([]))
    assert m["mota"] == 0.0 and m["fn"] == 1 and m["hota"] == 0.0 and m["idf1"] == 0.0
    np.testing.assert_allclose(
        box_iou([[0, 0, 10, 10]], [[5, 0, 15, 10], [20, 20, 30, 30]]), [[1 / 3, 0.0]]
    )


def test_matches_trackeval():
    pytest.importorskip(
        "trackeval", reason="TrackEval oracle not installed (make test installs it)"
    )
    from robopercept.testing.trackeval_oracle import trackeval_metrics

    g = read_mot(need_dataset("pets2009_s3mf1") / "gt" / "gt.txt")
    gt = MotTable(
        g.frame, g.id, g.xyxy, np.ones(len(g)), np.ones(len(g), dtype=np.int64), np.ones(len(g))
    )
    rng = np.random.default_rng(0)
    keep = rng.random(len(gt)) > 0.1
    ids = gt.id.copy()
    ids[(gt.frame > 50) & (ids == 2)] = 99
    ids[(gt.frame > 70) & (ids == 3)] = 2  # id swap
    xy = gt.xyxy + rng.normal(0, 3, gt.xyxy.shape)
    nf = 40
    f_fp = rng.integers(1, 108, nf)
    b_fp = rng.uniform(0, 600, (nf, 2))
    tr = MotTable(
        np.r_[gt.frame[keep], f_fp],
        np.r_[ids[keep], 200 + np.arange(nf)],
        np.r_[xy[keep], np.c_[b_fp, b_fp + np.array([30.0, 80.0])]],
        np.ones(keep.sum() + nf),
        np.ones(keep.sum() + nf, dtype=np.int64),
        np.ones(keep.sum() + nf),
    )
    ours = evaluate_mot(gt, tr, 107)
    ref = trackeval_metrics(gt, tr, 107)
    for k, v in ref.items():
        assert ours[k] == pytest.approx(v, abs=1e-6), k
    assert ours["id_switches"] >= 1 and 0 < ours["hota"] < 1
