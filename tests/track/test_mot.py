import pickle
import tracemalloc

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.core.errors import InvalidInputError
from robopercept.detect import ColorBlobDetector
from robopercept.eval.mot import evaluate_mot
from robopercept.io.motchallenge import MotTable, read_mot
from robopercept.sim.crossing import make_crossing_sequence
from robopercept.testing.peers import table_from_rows
from robopercept.track import MultiObjectTracker, TrackerConfig
from robopercept.track.gt_noise import gt_noise_detections
from robopercept.types import Detections


def _run(dets, images=None, frame_rate=25.0, config=None):
    trk = MultiObjectTracker(config, frame_rate=frame_rate)
    rows = []
    for f, d in enumerate(dets, 1):
        t = trk.update(d, None if images is None else images[f - 1])
        rows += [(f, int(t.track_id[k]), *t.xyxy[k]) for k in range(len(t))]
    return table_from_rows(rows)


@pytest.mark.parametrize("seed", [0, 1])
def test_simulated_crossing_with_blob_detections(seed):
    seq = make_crossing_sequence(seed=seed)
    det = ColorBlobDetector()
    images = [img for _, img in seq.frames()]
    m = evaluate_mot(
        seq.ground_truth(), _run([det.detect(im) for im in images], images), seq.n_frames
    )
    assert m["idf1"] >= 0.90 and m["mota"] >= 0.90, m
    # the sequence really has occlusions: some ground-truth boxes are partly hidden
    assert np.min(seq.ground_truth().visibility) < 0.7


def test_pets_gt_noise_vs_norfair_and_bytetrack():
    pytest.importorskip(
        "norfair", reason="peer tracker norfair not installed (make test installs it)"
    )
    pytest.importorskip(
        "trackers", reason="peer tracker ByteTrack (trackers) not installed (make test installs it)"
    )
    from robopercept.testing.peers import run_bytetrack, run_norfair

    g = read_mot(need_dataset("pets2009_s3mf1") / "gt" / "gt.txt")
    gt = MotTable(
        g.frame, g.id, g.xyxy, np.ones(len(g)), np.ones(len(g), dtype=np.int64), np.ones(len(g))
    )
    dets = gt_noise_detections(
        gt, 107, (768, 576), miss=0.05, jitter=2.0, false_positives=2.0, seed=0
    )
    ours = evaluate_mot(gt, _run(dets, frame_rate=7.0), 107)
    bt = evaluate_mot(gt, run_bytetrack(dets, 7.0), 107)
    nf = evaluate_mot(gt, run_norfair(dets), 107)
    print(
        {
            n: (round(r["mota"], 4), round(r["idf1"], 4))
            for n, r in (("ours", ours), ("bytetrack", bt), ("norfair", nf))
        }
    )
    assert ours["mota"] >= max(bt["mota"], nf["mota"]) - 1e-12
    assert ours["idf1"] >= max(bt["idf1"], nf["idf1"]) - 1e-12
    assert ours["mota"] > 0.94 and ours["idf1"] > 0.97 and ours["id_switches"] == 0


def test_empty_frames_many_detections_and_bad_boxes():
    trk = MultiObjectTracker()
    for _ in range(3):
        assert len(trk.update(Detections.empty())) == 0
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 2000, (500, 2))
    boxes = np.column_stack([xy, xy + 20])
    for k in range(4):
        out = trk.update(Detections(boxes + k, score=np.full(500, 0.9)))
    assert len(out) == 500 and len(np.unique(out.track_id)) == 500
    with pytest.raises(InvalidInputError, match="box 0 has x2 < x1"):
        trk.update(Detections([[10, 10, 5, 20]]))
    with pytest.raises(InvalidInputError, match="finite"):
        trk.update(Detections([[np.nan, 10, 5, 20]]))
    with pytest.raises(InvalidInputError, match="Detections"):
        trk.update(np.zeros((1, 4)))
    d = Detections(boxes[:2].copy(), score=np.full(2, 0.9))
    before = d.xyxy.copy()
    trk.update(d)
    assert np.array_equal(d.xyxy, before)  # input not mutated


def test_never_matches_across_classes():
    trk = MultiObjectTracker(TrackerConfig(min_hits=1))
    a = trk.update(Detections([[0, 0, 10, 10]], score=[0.9], class_id=[0]))
    b = trk.update(Detections([[0, 0, 10, 10]], score=[0.9], class_id=[1]))
    assert a.track_id[0] != b.track_id[0] and b.class_id[0] == 1


def test_identity_survives_occlusion_gap():
    trk = MultiObjectTracker()
    ids = []
    for f in range(40):
        box = [[10 + 3 * f, 50, 40 + 3 * f, 110]]
        d = Detections.empty() if 15 <= f < 22 else Detections(box, score=[0.9])  # hidden 7 frames
        t = trk.update(d)
        ids += t.track_id.tolist()
    assert set(ids) == {1}


def test_bounded_memory_over_1e5_frames():
    """Everything the tracker retains (its pickled state) stays the same size from frame 2000 to
    frame 100000, and the last 3000 frames allocate nothing that survives (tracemalloc only
    there: tracing all 1e5 frames cost 5 minutes)."""
    trk = MultiObjectTracker(TrackerConfig(max_age=10))
    # 200 distinct frames (objects sweeping, appearing and disappearing), replayed cyclically
    pool = []
    for f in range(200):
        k, n = f % 50, (f // 7) % 4
        xy = np.array(
            [[100 + 2 * k + 100 * i, 100 + 50 * i] for i in range(n)], dtype=float
        ).reshape(-1, 2)
        pool.append(Detections(np.column_stack([xy, xy + 30]), score=np.full(n, 0.9)))
    state = []
    for f in range(97_000):
        if f in (2000, 50_000):
            state.append(len(pickle.dumps(trk)))
        trk.update(pool[f % 200])
    state.append(len(pickle.dumps(trk)))
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    for f in range(97_000, 100_000):
        trk.update(pool[f % 200])
    now, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert max(state) - min(state) < 64 * 1024, state  # no growth of retained state
    assert now - base < 256 * 1024
    assert trk.num_live < 50 and trk._next_pid > 1000  # identities keep being created and deleted


def test_appearance_image_path():
    seq = make_crossing_sequence(n_objects=3, n_frames=30, seed=3)
    img = seq.render(5)[0]
    d = ColorBlobDetector().detect(img)
    trk = MultiObjectTracker(TrackerConfig(min_hits=1))
    out = trk.update(d, img)
    assert len(out) == len(d) >= 3
    # the image path keeps one L1-normalised colour histogram per track, and the objects
    # (different colours) have clearly different ones
    from robopercept.track.mot import _hist_distance, colour_histograms

    h = colour_histograms(img, d.xyxy, (16, 4))
    np.testing.assert_allclose(h.sum(axis=1), 1.0, atol=1e-9)
    dist = _hist_distance(h, h)
    assert (
        np.allclose(np.diag(dist), 0.0, atol=1e-6) and dist[~np.eye(len(h), dtype=bool)].min() > 0.3
    )


def test_tracker_config_rejects_bad_thresholds():
    for bad in ({"high_score": -1.0}, {"low_score": 0.6, "high_score": 0.5}, {"min_hits": 0}):
        with pytest.raises(InvalidInputError, match="TrackerConfig"):
            TrackerConfig(**bad)


def test_a_flood_of_detections_is_capped():
    """Reliability D28: 10^4 boxes in one frame are cut to the best max_detections (counted),
    so a frame costs bounded time and memory."""
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 5000, (10_000, 2))
    d = Detections(np.column_stack([xy, xy + 10]), score=rng.uniform(0.6, 1, 10_000))
    trk = MultiObjectTracker(
        TrackerConfig(min_hits=1, max_detections=500, score_scale="probability")
    )
    out = trk.update(d)
    assert trk.dropped_detections == 9_500 and len(out) == 500
    assert out.score.min() >= np.sort(d.score)[-500] - 1e-12  # the best ones kept
    with pytest.raises(InvalidInputError, match="max_detections"):
        TrackerConfig(max_detections=0)


def test_tracker_contract():
    from robopercept.testing import check_tracker

    check_tracker(lambda: MultiObjectTracker(TrackerConfig(min_hits=2)))
    check_tracker(lambda: MultiObjectTracker(TrackerConfig(min_hits=1)), seed=3)


def test_a_float_image_is_refused_with_a_message():
    d = Detections([[0, 0, 10, 10]], score=[0.9])
    with pytest.raises(InvalidInputError, match="image"):
        MultiObjectTracker().update(d, np.zeros((20, 20, 3), np.float64))


def test_exact_duplicates_and_bad_thresholds():
    """Reliability (probe 'DG undoc.'): an exact duplicate box started a second track, and
    match_iou NaN or 5 was accepted (matching nothing)."""
    trk = MultiObjectTracker(TrackerConfig(min_hits=1, score_scale="probability"))
    d = Detections([[0, 0, 10, 10], [20, 20, 30, 30], [0, 0, 10, 10]], score=[0.7, 0.8, 0.9])
    out = trk.update(d)
    assert len(out) == 2 and trk.duplicate_detections == 1
    assert sorted(out.data["detection"].tolist()) == [1, 2]  # the caller's indices, best kept
    for bad in ({"match_iou": np.nan}, {"match_iou": 5.0}, {"reid_gate": -1.0}):
        with pytest.raises(InvalidInputError, match="TrackerConfig"):
            TrackerConfig(**bad)


def test_scores_far_outside_zero_one_are_ranked_not_thresholded():
    """Reliability D31: a score of 1e6 (or -5) was compared with thresholds made for [0, 1]."""
    base = [[0, 0, 10, 10], [50, 50, 60, 60], [100, 0, 110, 10]]
    a, b = MultiObjectTracker(), MultiObjectTracker()
    for k in range(3):
        box = np.array(base, dtype=float) + k
        ta = a.update(Detections(box, score=[1e6, 5e5, -5.0]))
        tb = b.update(Detections(box, score=[0.9, 0.8, 0.1]))
    assert np.array_equal(ta.track_id, tb.track_id) and len(ta) == 2  # same ranks, same tracks
