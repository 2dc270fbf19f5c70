"""Identity-keeping multi-object tracker over :class:`Detections` -> :class:`Tracks`.

Per track a constant-velocity Kalman filter over ``(cx, cy, w, h)`` (noise scaled by the box
height), vectorised over tracks. Each frame:

1. predict every track;
2. match high-confidence detections (``confidence >= high_score``) to confirmed and lost
   tracks by ``1 - IoU`` (a lost track's IoU is the better of its prediction and its last
   box; optionally blended with appearance when an image is given); a lost track may also be
   re-activated by a confident detection inside its Kalman motion gate (and, with an image,
   of similar appearance: HSV histogram, aspect ratio);
3. match low-confidence detections to the still unmatched confirmed tracks by IoU (recovers
   partly occluded objects);
4. match the remaining high-confidence detections to tentative tracks;
5. start tentative tracks from unmatched detections with ``confidence >= new_track_score``.

A detection's confidence is its score's quantile among the detector's scores by default
(:class:`TrackerConfig` ``score_scale``), so thresholds do not depend on the score's scale.

Lifecycle: *tentative* until ``min_hits`` consecutive hits (then it gets its public id), then
*confirmed*; a confirmed track that misses a frame is *lost*; lost tracks are deleted after
``max_age`` missed frames, tentative tracks at their first miss. Detections of different classes
are never matched. Memory holds only live tracks, so it is bounded over any run length.
The input detections are never modified.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import check_image
from robopercept.filters.kalman import kf_predict, kf_update
from robopercept.track.scores import ScoreQuantiles
from robopercept.types import Detections, Tracks
from robopercept.types.boxes import box_iou, cxcywh_to_xyxy, xyxy_to_cxcywh

__all__ = ["MultiObjectTracker", "TrackerConfig"]

TENTATIVE, CONFIRMED, LOST = 0, 1, 2
_H = np.hstack([np.eye(4), np.zeros((4, 4))])
_BIG = 1e6


SCORE_SCALES = ("quantile", "probability")


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker thresholds.

    Score thresholds (``low_score``, ``high_score``, ``new_track_score``) are in [0, 1] and
    apply, by ``score_scale``, to

    - ``"quantile"`` (default): the detection's score *rank* — the fraction of the reference
      scores at or below it (:class:`~robopercept.track.scores.ScoreQuantiles`; the reference is
      ``score_reference`` given to the tracker, e.g. a whole det.txt, else every score seen so
      far). Independent of the detector's score scale: MOTChallenge files with scores 0-139,
      SORT's thresholded 0.5-1 probabilities and raw logits all mean the same thing.
    - ``"probability"``: the score itself, for a detector whose scores are calibrated
      probabilities (scores outside [0, 1] raise). Better when nearly every detection is true:
      the quantile defaults then hold back the lowest-scored 40 % from starting tracks
      (measured in ``benchmarks/bench_track.py``: IDF1 0.917 vs 0.964 at 200 objects).
    """

    score_scale: str = "quantile"
    high_score: float = 0.2
    low_score: float = 0.05
    new_track_score: float = 0.4
    match_iou: float = 0.2  # minimum IoU (with the prediction or, if lost, the last box)
    low_match_iou: float = 0.5
    tentative_iou: float = 0.3
    min_hits: int = 2
    max_age: int = 30
    #: chi-square gate (4 dof; 13.28 = 99 %) of a lost track's re-activation by its motion
    #: prediction alone; 0 turns it off
    reactivation_gate: float = 13.28
    #: with an image, the gate of a re-activation that also looks like the track (appearance
    #: distance < ``reid_distance``): appearance confirms, so motion may be less certain
    reid_gate: float = 30.0
    appearance_weight: float = 0.0  # weight of appearance in the IoU cost (needs the image)
    reid_distance: float = 0.7  # max appearance distance of a re-activation (with the image)
    std_position: float = 1.0 / 20
    std_velocity: float = 1.0 / 80
    hist_bins: tuple[int, int] = (16, 4)
    #: detections per frame beyond this are dropped, lowest scores first, and counted in
    #: ``MultiObjectTracker.dropped_detections``: the association is quadratic in their number
    #: (10^4 boxes in one frame took 28 s and 6 GB; reliability D28)
    max_detections: int = 2000

    def __post_init__(self) -> None:
        if self.score_scale not in SCORE_SCALES:
            raise InvalidInputError(
                f"TrackerConfig: score_scale must be one of {', '.join(SCORE_SCALES)}, got {self.score_scale!r}"
            )
        if self.max_detections < 1:
            raise InvalidInputError(
                f"TrackerConfig: expected max_detections >= 1, got {self.max_detections}"
            )
        if not (0 <= self.low_score <= self.high_score <= 1 + 1e-9 and self.high_score > 0):
            raise InvalidInputError(
                f"TrackerConfig: expected 0 <= low_score <= high_score <= 1, got {self.low_score}, {self.high_score}"
            )
        if not 0 <= self.new_track_score <= 1:
            raise InvalidInputError(
                f"TrackerConfig: expected 0 <= new_track_score <= 1, got {self.new_track_score}"
            )
        for name in ("match_iou", "low_match_iou", "tentative_iou", "appearance_weight"):
            v = getattr(self, name)
            if not 0 <= v <= 1:  # reliability: NaN or 5 was accepted and matched nothing
                raise InvalidInputError(f"TrackerConfig: expected 0 <= {name} <= 1, got {v}")
        for name in ("reactivation_gate", "reid_gate", "reid_distance"):
            v = getattr(self, name)
            if not (v >= 0 and np.isfinite(v)):
                raise InvalidInputError(f"TrackerConfig: expected finite {name} >= 0, got {v}")
        for name in ("std_position", "std_velocity"):
            v = getattr(self, name)
            if not (v > 0 and np.isfinite(v)):
                raise InvalidInputError(f"TrackerConfig: expected finite {name} > 0, got {v}")
        if self.min_hits < 1 or self.max_age < 0:
            raise InvalidInputError(
                f"TrackerConfig: expected min_hits >= 1 and max_age >= 0, got {self.min_hits}, {self.max_age}"
            )


@dataclass
class _State:
    mean: np.ndarray = field(default_factory=lambda: np.zeros((0, 8)))
    cov: np.ndarray = field(default_factory=lambda: np.zeros((0, 8, 8)))
    uid: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # internal id
    pid: np.ndarray = field(
        default_factory=lambda: np.zeros(0, dtype=np.int64)
    )  # public id (-1 tentative)
    cls: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    state: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    hits: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    age: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    misses: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    score: np.ndarray = field(default_factory=lambda: np.zeros(0))
    last: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    hist: np.ndarray | None = None

    def select(self, keep: np.ndarray) -> None:
        for name in (
            "mean",
            "cov",
            "uid",
            "pid",
            "cls",
            "state",
            "hits",
            "age",
            "misses",
            "score",
            "last",
        ):
            setattr(self, name, getattr(self, name)[keep])
        if self.hist is not None:
            self.hist = self.hist[keep]


_xyxy_to_z = xyxy_to_cxcywh  # the Kalman measurement is the box centre and size


def _first_of_equal_rows(key: np.ndarray) -> np.ndarray:
    """Sorted indices of each distinct row's first occurrence in ``key (N, K)`` (as
    ``np.unique(key, axis=0, return_index=True)[1]`` up to order; a pairwise comparison for the
    few boxes of a frame, where ``np.unique(axis=0)`` cost a third of a tracker step)."""
    if len(key) > 256:
        return np.sort(np.unique(key, axis=0, return_index=True)[1])
    same = (key[:, None, :] == key[None, :, :]).all(axis=2)
    return np.flatnonzero(~np.tril(same, -1).any(axis=1))


def _z_to_xyxy(z: np.ndarray) -> np.ndarray:
    """Boxes of states ``(cx, cy, w, h, ...)``, sizes floored at 1e-3 px."""
    return cxcywh_to_xyxy(np.column_stack([z[:, :2], np.maximum(z[:, 2:4], 1e-3)]))


def colour_histograms(
    image: np.ndarray, xyxy: np.ndarray, bins: tuple[int, int] = (16, 4)
) -> np.ndarray:
    """L1-normalised hue x saturation histograms ``(N, bins[0] * bins[1])`` of the boxes' central
    region (the inner 80 %, which holds less background)."""
    import cv2

    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    H, W = image.shape[:2]
    out = np.zeros((len(xyxy), bins[0] * bins[1]), dtype=np.float64)
    for k, (x1, y1, x2, y2) in enumerate(xyxy):
        dx, dy = 0.1 * (x2 - x1), 0.1 * (y2 - y1)
        a, b = int(np.clip(np.floor(x1 + dx), 0, W - 1)), int(np.clip(np.ceil(x2 - dx), 1, W))
        c, d = int(np.clip(np.floor(y1 + dy), 0, H - 1)), int(np.clip(np.ceil(y2 - dy), 1, H))
        if b <= a or d <= c:
            continue
        h = cv2.calcHist([hsv[c:d, a:b]], [0, 1], None, list(bins), [0, 180, 0, 256]).ravel()
        s = h.sum()
        out[k] = h / s if s > 0 else h
    return out


def _hist_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hellinger distance matrix in [0, 1] between L1-normalised histograms."""
    bc = np.sqrt(a)[:, None, :] * np.sqrt(b)[None, :, :]
    return np.sqrt(np.clip(1.0 - bc.sum(-1), 0.0, 1.0))


class MultiObjectTracker:
    """Stateful tracker: call :meth:`update` once per frame, in order."""

    def __init__(
        self,
        config: TrackerConfig | None = None,
        frame_rate: float = 25.0,
        score_reference: np.ndarray | None = None,
    ) -> None:
        """``score_reference``: the detector's scores that define the quantile scale (e.g. every
        score of the sequence's detection file); None: the scores seen so far."""
        self.config = TrackerConfig() if config is None else config
        if not frame_rate > 0:
            raise InvalidInputError(f"frame_rate: expected > 0 fps, got {frame_rate}")
        self.frame_rate = float(frame_rate)
        self._quantiles = ScoreQuantiles(score_reference)
        self._running = score_reference is None
        self._s = _State()
        self._next_uid = 0
        self._next_pid = 1
        self.frame = 0
        self.dropped_detections = 0
        self.duplicate_detections = 0  # exact duplicates dropped (the best-scored one kept)
        dt = 1.0
        self._F = np.eye(8)
        self._F[:4, 4:] = dt * np.eye(4)

    @property
    def num_live(self) -> int:
        return len(self._s.uid)

    def _noise(self, h: np.ndarray, q: bool) -> np.ndarray:
        """Diagonal process (``q``: ``(N, 8, 8)``) or measurement (``(N, 4, 4)``) noise for box
        heights ``h (N,)`` px: position std ``std_position * h``, velocity ``std_velocity * h``."""
        c = self.config
        h = np.maximum(h, 1.0)
        d = 8 if q else 4
        out = np.zeros((len(h), d, d))
        diag = out.reshape(len(h), d * d)[:, :: d + 1]  # a view of the diagonals
        diag[:, :4] = ((c.std_position * h) ** 2)[:, None]
        if q:
            diag[:, 4:] = ((c.std_velocity * h) ** 2)[:, None]
        return out

    def _mahalanobis(self, t: np.ndarray, det_box: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distances ``(len(t), len(det_box))`` of the detections' boxes
        from tracks ``t``'s predicted measurement."""
        s = self._s
        z = _xyxy_to_z(det_box)
        S = s.cov[t][:, :4, :4] + self._noise(s.mean[t, 3], False)
        diff = z[None, :, :] - s.mean[t][:, None, :4]
        Si = np.linalg.inv(S)
        return np.einsum("tdi,tij,tdj->td", diff, Si, diff)

    def confidence(self, scores: np.ndarray) -> np.ndarray:
        """Scores ``(N,)`` on the scale of the config's thresholds (see ``score_scale``)."""
        if self.config.score_scale == "probability":
            bad = (scores < 0) | (scores > 1)
            if bad.any():
                raise InvalidInputError(
                    f"detections: score_scale 'probability' needs scores in [0, 1], got {scores[bad][0]:g} (use score_scale='quantile')"
                )
            return scores
        if self._running:
            self._quantiles.update(scores)
        return self._quantiles(scores)

    def update(self, detections: Detections, image: np.ndarray | None = None) -> Tracks:
        """Advance one frame with ``detections`` (optionally the frame ``image`` for appearance);
        returns the confirmed tracks seen in this frame (``data["detection"]``: each one's index
        in ``detections``). Exact duplicate boxes are merged (the best score kept, counted in
        ``duplicate_detections``)."""
        if not isinstance(detections, Detections):
            raise InvalidInputError(
                f"detections: expected Detections, got {type(detections).__name__}"
            )
        if image is not None:  # reliability D30: a float image was a cv2.error deep inside
            check_image(image, "image")
        c = self.config
        s = self._s
        self.frame += 1
        kept = np.arange(len(detections))  # indices into the caller's detections
        if len(detections) > 1:  # exact duplicates (one box twice) would start a second track
            key = np.column_stack([detections.xyxy, detections.class_id])
            order = np.argsort(-detections.score, kind="stable")
            first = _first_of_equal_rows(key[order])
            if len(first) < len(detections):
                self.duplicate_detections += len(detections) - len(first)
                kept = np.sort(order[first])
                detections = detections[kept]
        if len(detections) > c.max_detections:
            top = np.sort(np.argsort(-detections.score, kind="stable")[: c.max_detections])
            self.dropped_detections += len(detections) - len(top)
            detections, kept = detections[top], kept[top]
        if len(s.uid):  # 1. predict
            s.mean, s.cov = kf_predict(s.mean, s.cov, self._F, self._noise(s.mean[:, 3], True))
            s.mean[:, 2:4] = np.maximum(s.mean[:, 2:4], 1e-3)
        s.age += 1
        det_box, det_score = detections.xyxy, detections.score
        level = self.confidence(det_score)
        nd = len(det_box)
        det_hist = (
            colour_histograms(image, det_box, c.hist_bins) if (image is not None and nd) else None
        )
        if det_hist is not None and s.hist is None:
            s.hist = np.zeros((len(s.uid), det_hist.shape[1]))
        ctx = self._context(detections, det_hist, level)
        det_used = np.zeros(nd, dtype=bool)
        trk_matched = np.full(len(s.uid), -1, dtype=np.int64)
        pools = {
            "high": level >= c.high_score,
            "low": (level >= c.low_score) & (level < c.high_score),
        }
        for stage in STAGES:  # 2.-4. the association cascade
            trk = np.flatnonzero(stage.tracks(s, trk_matched))
            det = np.flatnonzero(pools[stage.detections] & ~det_used)
            if len(trk) and len(det):
                cost, limit = stage.cost(self, ctx, trk, det)
                r, k = associate(cost, limit)
                trk_matched[trk[r]] = det[k]
                det_used[det[k]] = True
        self._correct(trk_matched, det_box, det_score, det_hist)
        out = self._age_out(trk_matched)
        out = self._spawn(out, ~det_used & (level >= c.new_track_score), detections, det_hist)
        di = out.data["detection"]  # 5. new tracks above; report the caller's indices
        out.data["detection"] = np.where(di >= 0, kept[np.maximum(di, 0)], -1)
        return out

    def _context(
        self, detections: Detections, det_hist: np.ndarray | None, level: np.ndarray
    ) -> _Context:
        """IoU, class agreement and appearance distance between every track and detection."""
        s = self._s
        det_box = detections.xyxy
        track_box = _z_to_xyxy(s.mean[:, :4]) if len(s.uid) else np.zeros((0, 4))
        app = (
            _hist_distance(s.hist, det_hist)
            if (det_hist is not None and s.hist is not None and len(s.uid))
            else None
        )
        if app is not None:
            # appearance = 0.8 colour (Hellinger) + 0.2 aspect-ratio change (|log ratio|, capped at 1)
            ar_t = s.mean[:, 2] / np.maximum(s.mean[:, 3], 1e-6)
            dz = _xyxy_to_z(det_box)
            ar_d = dz[:, 2] / np.maximum(dz[:, 3], 1e-6)
            app = 0.8 * app + 0.2 * np.minimum(np.abs(np.log(ar_t[:, None] / ar_d[None, :])), 1.0)
        iou = box_iou(track_box, det_box)
        if len(s.uid):  # a lost track also overlaps where it was last seen
            lost = s.state == LOST
            iou[lost] = np.maximum(iou[lost], box_iou(_z_to_xyxy(s.last[lost]), det_box))
        return _Context(
            iou,
            s.cls[:, None] == detections.class_id[None, :],
            app,
            det_box,
            level,
        )

    def _correct(
        self,
        trk_matched: np.ndarray,
        det_box: np.ndarray,
        det_score: np.ndarray,
        det_hist: np.ndarray | None,
    ) -> None:
        """Kalman update of the matched tracks; tentative ones with enough hits are confirmed."""
        c, s = self.config, self._s
        m = np.flatnonzero(trk_matched >= 0)
        if not len(m):
            return
        dk = trk_matched[m]
        z = _xyxy_to_z(det_box[dk])
        r = kf_update(s.mean[m], s.cov[m], z, _H, self._noise(z[:, 3], False))
        s.mean[m], s.cov[m] = r.x, r.P
        s.last[m] = z
        s.hits[m] += 1
        s.misses[m] = 0
        s.score[m] = det_score[dk]
        s.state[m] = np.where(s.state[m] == LOST, CONFIRMED, s.state[m])
        if det_hist is not None and s.hist is not None:
            s.hist[m] = 0.8 * s.hist[m] + 0.2 * det_hist[dk]
            s.hist[m] /= np.maximum(s.hist[m].sum(1, keepdims=True), 1e-12)
        promote = m[(s.state[m] == TENTATIVE) & (s.hits[m] >= c.min_hits)]
        s.state[promote] = CONFIRMED
        s.pid[promote] = np.arange(self._next_pid, self._next_pid + len(promote))
        self._next_pid += len(promote)

    def _age_out(self, trk_matched: np.ndarray) -> Tracks:
        """Count misses, lose/delete tracks; returns the confirmed tracks matched this frame."""
        c, s = self.config, self._s
        miss = trk_matched < 0
        s.misses[miss] += 1
        s.hits[miss] = 0
        s.state[miss & (s.state == CONFIRMED)] = LOST
        keep = ~((miss & (s.state == TENTATIVE)) | (s.misses > c.max_age))
        out_idx = np.flatnonzero((trk_matched >= 0) & keep & (s.state == CONFIRMED))
        out = Tracks._trusted(
            xyxy=_z_to_xyxy(s.mean[out_idx, :4]),
            score=s.score[out_idx],
            class_id=s.cls[out_idx],
            track_id=s.pid[out_idx],
            age=s.age[out_idx],
            hits=s.hits[out_idx],
            misses=s.misses[out_idx],
            data={"detection": trk_matched[out_idx]},
        )
        s.select(keep)
        return out

    def _spawn(
        self,
        out: Tracks,
        start: np.ndarray,
        detections: Detections,
        det_hist: np.ndarray | None,
    ) -> Tracks:
        """Start tracks from the detections flagged in ``start``; with ``min_hits <= 1`` they
        are confirmed (and output) at once."""
        c, s = self.config, self._s
        det_box, det_score, det_cls = detections.xyxy, detections.score, detections.class_id
        new = np.flatnonzero(start)
        if not len(new):
            return out
        z = _xyxy_to_z(det_box[new])
        mean = np.hstack([z, np.zeros((len(new), 4))])
        std = np.column_stack(
            [2 * c.std_position * z[:, 3]] * 4 + [10 * c.std_velocity * z[:, 3]] * 4
        )
        cov = np.einsum("ni,ij->nij", np.maximum(std, 1e-3) ** 2, np.eye(8))
        n0 = len(s.uid)
        s.mean = np.vstack([s.mean, mean])
        s.cov = np.concatenate([s.cov, cov])
        s.uid = np.concatenate([s.uid, np.arange(self._next_uid, self._next_uid + len(new))])
        self._next_uid += len(new)
        s.pid = np.concatenate([s.pid, np.full(len(new), -1)])
        s.cls = np.concatenate([s.cls, det_cls[new]])
        first = c.min_hits <= 1
        s.state = np.concatenate([s.state, np.full(len(new), CONFIRMED if first else TENTATIVE)])
        s.hits = np.concatenate([s.hits, np.ones(len(new), dtype=np.int64)])
        s.age = np.concatenate([s.age, np.ones(len(new), dtype=np.int64)])
        s.misses = np.concatenate([s.misses, np.zeros(len(new), dtype=np.int64)])
        s.score = np.concatenate([s.score, det_score[new]])
        s.last = np.vstack([s.last, z])
        if s.hist is not None:
            extra = det_hist[new] if det_hist is not None else np.zeros((len(new), s.hist.shape[1]))
            s.hist = np.vstack([s.hist, extra])
        if not first:
            return out
        s.pid[n0:] = np.arange(self._next_pid, self._next_pid + len(new))
        self._next_pid += len(new)
        add = np.arange(n0, n0 + len(new))
        born = Tracks._trusted(
            xyxy=det_box[new].copy(),
            score=det_score[new],
            class_id=det_cls[new],
            track_id=s.pid[add],
            age=s.age[add],
            hits=s.hits[add],
            misses=s.misses[add],
            data={"detection": new},
        )
        return Tracks.concat([out, born])


@dataclass
class _Context:
    """Per-frame similarity between tracks (rows) and detections (columns)."""

    iou: np.ndarray
    same_cls: np.ndarray
    app: np.ndarray | None
    det_box: np.ndarray
    det_level: np.ndarray  # detection confidence on the thresholds' scale


def associate(cost: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-cost one-to-one assignment (Hungarian, SciPy) of rows to columns of ``cost``
    (``inf`` = forbidden); returns the matched ``(rows, cols)`` whose cost is at most ``limit``."""
    cst = np.where(np.isfinite(cost), cost, _BIG)
    r, k = linear_sum_assignment(cst)
    ok = cst[r, k] <= limit
    return r[ok], k[ok]


def _iou_cost(
    trk: MultiObjectTracker, ctx: _Context, t: np.ndarray, d: np.ndarray, min_iou: float
) -> tuple[np.ndarray, float]:
    sub = ctx.iou[np.ix_(t, d)]
    cost = np.where((sub >= min_iou) & ctx.same_cls[np.ix_(t, d)], 1.0 - sub, np.inf)
    return cost, 1.0 - min_iou


def _main_cost(
    trk: MultiObjectTracker, ctx: _Context, t: np.ndarray, d: np.ndarray
) -> tuple[np.ndarray, float]:
    """``1 - IoU`` (blended with appearance when there is an image) for pairs overlapping by
    ``match_iou``; a lost track may also be re-activated by a confident detection inside its
    motion gate (squared Mahalanobis distance of the box under the track's predicted
    covariance <= ``reactivation_gate``) that, with an image, also looks like it
    (appearance distance < ``reid_distance``). Re-activations cost more than overlaps."""
    c, s = trk.config, trk._s
    sub_iou = ctx.iou[np.ix_(t, d)]
    gate = sub_iou >= c.match_iou
    cost = 1.0 - sub_iou
    sub_app = None if ctx.app is None else ctx.app[np.ix_(t, d)]
    lost = np.flatnonzero(s.state[t] == LOST)
    limit = c.reactivation_gate if sub_app is None else c.reid_gate
    if limit > 0 and len(lost):
        d2 = trk._mahalanobis(t[lost], ctx.det_box[d])
        ok = ~gate[lost] & (ctx.det_level[d] >= c.new_track_score) & (d2 <= limit)
        if sub_app is not None:
            ok &= sub_app[lost] < c.reid_distance
        cost[lost] = np.where(ok, 0.5 + 0.5 * d2 / limit, cost[lost])
        gate[lost] |= ok
    if sub_app is not None:
        cost = (1 - c.appearance_weight) * cost + c.appearance_weight * sub_app
    return np.where(gate & ctx.same_cls[np.ix_(t, d)], cost, np.inf), 1.0


@dataclass(frozen=True)
class _Stage:
    """One association stage: which tracks, which detection pool, how the cost is built."""

    name: str
    tracks: Callable[[_State, np.ndarray], np.ndarray]
    detections: str  # "high" or "low"
    cost: Callable[[MultiObjectTracker, _Context, np.ndarray, np.ndarray], tuple[np.ndarray, float]]


#: the association cascade, in order (ByteTrack-style, with appearance in the first stage)
STAGES = (
    _Stage(
        "high-score detections vs confirmed and lost tracks",
        lambda s, m: s.state != TENTATIVE,
        "high",
        _main_cost,
    ),
    _Stage(
        "low-score detections vs unmatched confirmed tracks",
        lambda s, m: (s.state == CONFIRMED) & (m < 0),
        "low",
        lambda trk, ctx, t, d: _iou_cost(trk, ctx, t, d, trk.config.low_match_iou),
    ),
    _Stage(
        "remaining high-score detections vs tentative tracks",
        lambda s, m: s.state == TENTATIVE,
        "high",
        lambda trk, ctx, t, d: _iou_cost(trk, ctx, t, d, trk.config.tentative_iou),
    ),
)
