"""Ours vs ByteTrack and norfair on public pedestrian sequences with their own detections, run
the way a user runs it (``robopercept track SEQ --detector det|FILE``, frames and all).

Three detection sets with different score scales: PETS09-S2L1's official MOT15 det.txt
(unnormalised, 0.01-139), SORT's Faster R-CNN file (thresholded probabilities 0.5-1) and
PETS2009 S3-MF1's det.txt (0-0.98). The peers get exactly the same boxes (clipped to the
image, as the pipeline does) with the raw scores."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.eval.mot import evaluate_mot
from robopercept.io.motchallenge import read_mot
from robopercept.pipelines.tracking import _clip_to_image, run_tracking
from robopercept.types import Detections

KEYS = ("mota", "idf1", "hota")


def _sequences():
    s2l1 = need_dataset("mot_sequences") / "PETS09-S2L1"
    s3 = need_dataset("pets2009_s3mf1")
    return {
        "S2L1 det.txt": (s2l1, "det", s2l1 / "det" / "det.txt"),
        "S2L1 Faster R-CNN": (s2l1, str(s2l1 / "det" / "det_frcnn_sort.txt"), None),
        "S3-MF1 det.txt": (s3, "det", s3 / "img" / "det.txt"),
    }


def _per_frame(det_file, n: int, size=(768, 576)) -> list[Detections]:
    d = read_mot(det_file)
    by = d.by_frame()
    out = []
    for f in range(1, n + 1):
        i = by.get(f)
        dets = Detections(d.xyxy[i], score=d.conf[i]) if i is not None else Detections.empty()
        out.append(_clip_to_image(dets, size)[0])
    return out


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    pytest.importorskip("norfair", reason="peer tracker norfair not installed (make test does)")
    pytest.importorskip(
        "trackers", reason="peer ByteTrack (trackers) not installed (make test does)"
    )
    from robopercept.testing.peers import run_bytetrack, run_norfair

    out = {}
    for name, (seq, detector, det_file) in _sequences().items():
        run = run_tracking(
            seq, out=tmp_path_factory.mktemp("trk"), detector=detector, frame_every=0
        )
        gt = read_mot(seq / "gt" / "gt.txt")
        n = int(run.metrics["frames"])
        dets = _per_frame(det_file or detector, n)
        out[name] = {
            "ours": run.metrics,
            "bytetrack": evaluate_mot(gt, run_bytetrack(dets, 7.0), n),
            "norfair": evaluate_mot(gt, run_norfair(dets), n),
        }
    return out


@pytest.mark.parametrize("name", ["S2L1 det.txt", "S2L1 Faster R-CNN", "S3-MF1 det.txt"])
def test_ours_at_least_bytetrack_and_norfair(results, name):
    r = results[name]
    print(name, {t: {k: round(m[k], 3) for k in KEYS} for t, m in r.items()})
    for k in KEYS:
        best_peer = max(r["bytetrack"][k], r["norfair"][k])
        assert r["ours"][k] >= best_peer, (name, k, r["ours"][k], best_peer)


def test_score_scale_does_not_change_the_result(tmp_path):
    """The quantile scale makes the tracker blind to the detector's score scale: the same
    det.txt with every score mapped through an increasing function gives the same tracks."""
    seq = need_dataset("mot_sequences") / "PETS09-S2L1"
    src = read_mot(seq / "det" / "det.txt")
    lines = []
    for f, b, s in zip(src.frame, src.xyxy, src.conf, strict=True):
        x, y, x2, y2 = b
        lines.append(f"{f},-1,{x},{y},{x2 - x},{y2 - y},{np.log1p(s) * 7 - 3:.9g},-1,-1,-1")
    (tmp_path / "det.txt").write_text("\n".join(lines) + "\n")
    a = run_tracking(seq, out=tmp_path / "a", detector="det", frame_every=0)
    b = run_tracking(seq, out=tmp_path / "b", detector=str(tmp_path / "det.txt"), frame_every=0)
    for k in (*KEYS, "id_switches", "fp", "fn"):
        assert a.metrics[k] == pytest.approx(b.metrics[k], abs=1e-12), k
