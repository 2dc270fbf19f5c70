"""Contract for multi-object trackers (``update(detections[, image]) -> Tracks``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from robopercept.types import Detections, Tracks

__all__ = ["check_tracker"]


def _scene(n_frames: int, seed: int) -> list[Detections]:
    """Three boxes moving apart at constant velocity, a detection missed now and then."""
    rng = np.random.default_rng(seed)
    start = np.array([[50.0, 50.0], [300.0, 60.0], [150.0, 300.0]])
    vel = np.array([[3.0, 1.0], [-2.0, 2.0], [1.0, -2.5]])
    frames = []
    for f in range(n_frames):
        xy = start + f * vel + rng.normal(0, 0.5, start.shape)
        keep = rng.uniform(size=3) > 0.05
        boxes = np.column_stack([xy, xy + 40.0])[keep]
        frames.append(Detections(boxes, score=np.full(len(boxes), 0.9)))
    return frames


def check_tracker(make: Callable[[], Any], n_frames: int = 60, seed: int = 0) -> None:
    """Assert the tracker contract.

    - ``update`` returns :class:`Tracks`; ids are unique within a frame;
    - three well-separated objects keep three identities (no switch) across the sequence;
    - an empty frame gives no tracks and no error; the input detections are not modified;
    - the same inputs give the same outputs (deterministic).
    """
    scene = _scene(n_frames, seed)
    runs = []
    for _ in range(2):
        trk = make()
        ids_per_frame = []
        for d in scene:
            before = d.xyxy.copy()
            out = trk.update(d)
            assert isinstance(out, Tracks), f"update returned {type(out).__name__}"
            np.testing.assert_array_equal(d.xyxy, before)
            ids = out.track_id.tolist()
            assert len(ids) == len(set(ids)), f"duplicate ids in one frame: {ids}"
            ids_per_frame.append(tuple(sorted(ids)))
        assert len(trk.update(Detections.empty())) == 0
        runs.append(ids_per_frame)
    assert runs[0] == runs[1], "the same input gave different tracks"
    seen = {i for ids in runs[0] for i in ids}
    assert len(seen) == 3, f"three objects got {len(seen)} identities: {sorted(seen)}"
