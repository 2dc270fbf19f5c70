"""Camera frames -> detections -> tracks -> the sightings a :class:`VisualLog` holds.

:class:`SightingCollector` runs a detector and the identity-keeping tracker frame by frame,
keeps the boxes that can be trusted as point observations (inside the image, of the expected
shape) and records, per kept track, the box centre, box height, class and id. For robustness
tests it can inject the tracker's typical failures with known truth: missed detections (before
the tracker) and identity switches (after it): a track taking a fresh id (fragmentation) or two
tracks of one frame exchanging their ids (a swap).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_text
from robopercept.core.errors import InvalidInputError
from robopercept.detect.base import DetectorBase
from robopercept.track.mot import MultiObjectTracker, TrackerConfig
from robopercept.types import Detections, Tracks

__all__ = ["InjectedSwitch", "SightingCollector", "point_like"]


def point_like(
    det: Detections, size: tuple[int, int], aspect: tuple[float, float] | None, border: float = 1.0
) -> np.ndarray:
    """Select the boxes usable as point observations.

    Mask of boxes whose centre is a good point observation: not touching the image border
    (a truncated box's centre is biased) and, with ``aspect = (lo, hi)``, whose height / width
    lies in that range (a box of the wrong shape is a partial occlusion or two merged objects).
    """
    b = det.xyxy
    w, h = size
    ok = (b[:, 0] > border) & (b[:, 1] > border) & (b[:, 2] < w - border) & (b[:, 3] < h - border)
    if aspect is not None:
        ar = (b[:, 3] - b[:, 1]) / np.maximum(b[:, 2] - b[:, 0], 1e-9)
        ok &= (ar >= aspect[0]) & (ar <= aspect[1])
    return ok


@dataclass(frozen=True)
class InjectedSwitch:
    """An injected identity fault.

    An identity fault injected at ``frame``: ``kind`` ``fragment`` (track ``old`` continues
    as ``new``) or ``swap`` (tracks ``old`` and ``new`` exchange ids from this frame).
    """

    frame: int
    kind: str
    old: int
    new: int


class SightingCollector:
    """Accumulates sightings frame by frame (see the module docstring).

    ``class_key`` names the detection data column used as the class (e.g. the colour blob
    detector's ``hue_bin``); None uses ``class_id``. ``miss_rate`` drops that fraction of
    detections; ``switch_rate`` is the per-track probability, at each of its frames, scaled so
    that about that fraction of tracks suffer one identity fault over their life
    (``switch_life`` frames, the expected track length). With ``pixel_boxes`` the boxes are
    integer pixel bounds with an exclusive end (``x + w``, as connected components give them), so
    the centre of the box's pixels is ``(x1 + x2) / 2 - 0.5``.
    """

    def __init__(
        self,
        detector: DetectorBase,
        size: tuple[int, int],
        *,
        frame_rate: float = 5.0,
        tracker: TrackerConfig | None = None,
        class_key: str | None = None,
        aspect: tuple[float, float] | None = None,
        miss_rate: float = 0.0,
        switch_rate: float = 0.0,
        switch_life: int = 20,
        rng: np.random.Generator | None = None,
        pixel_boxes: bool = True,
    ) -> None:
        for name, v in (("miss_rate", miss_rate), ("switch_rate", switch_rate)):
            if not 0.0 <= v < 1.0:
                raise InvalidInputError(f"{name}: expected a fraction in [0, 1), got {v}")
        if (miss_rate or switch_rate) and rng is None:
            raise InvalidInputError("miss_rate / switch_rate: need an rng")
        self.detector, self.size = detector, size
        self.tracker = MultiObjectTracker(
            tracker or TrackerConfig(score_scale="probability", min_hits=1, max_age=5),
            frame_rate=frame_rate,
        )
        self.class_key, self.aspect = class_key, aspect
        self.centre_offset = 0.5 if pixel_boxes else 0.0
        self.miss_rate, self.rng = miss_rate, rng
        self.p_switch = switch_rate / max(switch_life, 1)
        self.rename: dict[int, int] = {}  # tracker id -> id reported (after injected faults)
        self.next_id = 1_000_000
        self.injected: list[InjectedSwitch] = []
        self.rows: list[np.ndarray] = []
        self.extra: list[np.ndarray] = []
        self.detections = 0
        self.kept = 0

    def add(
        self,
        k: int,
        image: np.ndarray,
        extra: np.ndarray | None = None,
        detections: Detections | None = None,
    ) -> Tracks:
        """Add one frame.

        Detect, filter, track frame ``k``; ``extra (N,)`` is a per-detection value carried
        to the sightings (e.g. the simulator's true object id); ``detections`` are the
        collector's detector's output on ``image`` when the caller has it already (else it
        runs here). Returns the frame's tracks.
        """
        det = self.detector(image) if detections is None else detections
        self.detections += len(det)
        keep = point_like(det, self.size, self.aspect)
        if self.miss_rate and self.rng is not None:
            keep &= self.rng.random(len(det)) >= self.miss_rate
        idx = np.flatnonzero(keep)
        det = det[idx]
        if self.class_key is not None:
            det = Detections(
                det.xyxy,
                score=np.ones(len(det)),
                class_id=np.asarray(det.data[self.class_key], dtype=np.int64),
            )
        else:
            det = Detections(det.xyxy, score=np.ones(len(det)), class_id=det.class_id)
        tr = self.tracker.update(det, image)
        self.kept += len(tr)
        if len(tr) == 0:
            return tr
        ids = np.array([self._reported(int(t)) for t in tr.track_id], dtype=np.int64)
        ids = self._inject(k, tr.track_id, ids)
        dj = np.asarray(tr.data["detection"], dtype=np.int64)
        di = idx[dj]
        b = det.xyxy[dj]  # the detection's own box: the tracker's is smoothed over frames
        uv = 0.5 * (b[:, :2] + b[:, 2:]) - self.centre_offset
        self.rows.append(
            np.column_stack([np.full(len(tr), k), ids, tr.class_id, uv, b[:, 3] - b[:, 1], b])
        )
        self.extra.append(extra[di] if extra is not None else np.full(len(tr), -1))
        return tr

    def _reported(self, t: int) -> int:
        return self.rename.get(t, t)

    def _inject(self, k: int, raw: np.ndarray, ids: np.ndarray) -> np.ndarray:
        if not self.p_switch or self.rng is None:
            return ids
        hit = np.flatnonzero(self.rng.random(len(ids)) < self.p_switch)
        for n in hit:
            others = [m for m in range(len(ids)) if m != n and m not in hit]
            if others and self.rng.random() < 0.5:  # swap with another track of this frame
                m = int(self.rng.choice(others))
                a, b = int(raw[n]), int(raw[m])
                ia, ib = self._reported(a), self._reported(b)
                self.rename[a], self.rename[b] = ib, ia
                ids[n], ids[m] = ib, ia
                self.injected.append(InjectedSwitch(k, "swap", ia, ib))
            else:
                new = self.next_id
                self.next_id += 1
                self.injected.append(InjectedSwitch(k, "fragment", int(ids[n]), new))
                self.rename[int(raw[n])] = new
                ids[n] = new
        return ids

    def arrays(self) -> dict[str, np.ndarray]:
        """The sightings as arrays.

        ``step, track, cls (N,)``, ``uv (N, 2)``, ``box_height (N,)``, ``xyxy (N, 4)`` and
        ``extra (N,)``.
        """
        r = np.concatenate(self.rows) if self.rows else np.zeros((0, 10))
        e = np.concatenate(self.extra) if self.extra else np.zeros(0)
        return {
            "step": r[:, 0].astype(np.int64),
            "track": r[:, 1].astype(np.int64),
            "cls": r[:, 2].astype(np.int64),
            "uv": r[:, 3:5],
            "box_height": r[:, 5],
            "xyxy": r[:, 6:10],
            "extra": e.astype(np.int64),
        }

    def write_tracks(self, path: str | os.PathLike[str]) -> Path:
        """Write the kept tracks.

        The kept tracks in MOTChallenge format (``frame`` 1-based, ``id``, left, top,
        width, height, 1, -1, -1, -1), with the ids as reported (after injected faults).
        """
        a = self.arrays()
        b = a["xyxy"]
        lines = [
            f"{int(f) + 1},{int(t)},{x1:.2f},{y1:.2f},{x2 - x1:.2f},{y2 - y1:.2f},1,-1,-1,-1"
            for f, t, (x1, y1, x2, y2) in zip(a["step"], a["track"], b.tolist(), strict=True)
        ]
        return atomic_write_text(path, "\n".join(lines) + ("\n" if lines else ""))
