"""Peer trackers run on exactly our detections (benchmarks and comparison tests only; installed
by the Makefile with ``--no-deps`` so they cannot replace the contrib OpenCV)."""

from __future__ import annotations

import contextlib
import io
import warnings

import numpy as np

from robopercept.io.motchallenge import MotTable
from robopercept.types import Detections

__all__ = ["run_bytetrack", "run_norfair", "table_from_rows"]


def table_from_rows(rows: list[tuple]) -> MotTable:
    r = np.array(rows, dtype=np.float64).reshape(-1, 6)
    n = len(r)
    return MotTable(
        r[:, 0].astype(np.int64),
        r[:, 1].astype(np.int64),
        r[:, 2:6],
        np.ones(n),
        np.ones(n, dtype=np.int64),
        np.ones(n),
    )


def run_bytetrack(dets: list[Detections], frame_rate: float) -> MotTable:
    """The ``trackers`` package's ByteTrack with its defaults."""
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import supervision as sv
        from trackers import ByteTrackTracker

    tr = ByteTrackTracker(frame_rate=frame_rate)
    rows = []
    for f, d in enumerate(dets, 1):
        out = tr.update(
            sv.Detections(
                xyxy=d.xyxy.astype(np.float32),
                confidence=d.score.astype(np.float32),
                class_id=d.class_id,
            )
        )
        for k in range(len(out)):
            if out.tracker_id[k] >= 0:
                rows.append((f, int(out.tracker_id[k]), *out.xyxy[k]))
    return table_from_rows(rows)


def run_norfair(dets: list[Detections], distance_threshold: float = 0.7) -> MotTable:
    """norfair with IoU distance on box corners (its documented setup for boxes)."""
    from norfair import Detection, Tracker

    tr = Tracker(distance_function="iou", distance_threshold=distance_threshold)
    rows = []
    for f, d in enumerate(dets, 1):
        nd = [
            Detection(points=b.reshape(2, 2), scores=np.array([s, s]))
            for b, s in zip(d.xyxy, d.score, strict=True)
        ]
        for t in tr.update(detections=nd):
            p = t.estimate
            rows.append((f, int(t.id), p[0, 0], p[0, 1], p[1, 0], p[1, 1]))
    return table_from_rows(rows)
