"""Tracker identities as data association for visual SLAM, with their failures repaired.

A tracker's id is a strong hint but not the truth: tracks fragment (the same object under a new
id after a miss or a fast turn) and switch (an id jumps to another object). :class:`TrackAssociation`
keeps the map ``track id -> landmark`` and

* **merges** a track that is not yet mapped with an existing landmark of its class when its
  sightings fall inside that landmark's innovation gate (under the pose and map uncertainty)
  ``merge_after`` times in a row and no other landmark's gate holds them;
* **splits** a mapped track whose sightings the gate rejects ``split_after`` times in a row (the
  id moved to another object): the track is unmapped and starts over (merge or a new landmark);
  a track whose sighting shows another class than its landmark (or its pending sightings) is
  split at once (``split_by_class``; a class-gated tracker never changes a track's class);
* **initialises** a new landmark from a track that merged with nothing in ``merge_after``
  sightings, in inverse-depth form from its latest sighting (undelayed: the estimator holds
  the depth's uncertainty), with the inverse-depth prior from the box height when the object's
  height is known (:func:`~robopercept.slam.models.depth_from_height`).

Sightings without an id (``-1``) are first linked frame to frame by class and pixel distance
(``link_px``), so unknown association is the same machinery with a minimal tracker in front.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.stats import chi2

from robopercept.slam.models import PinholePixelModel, depth_from_height

__all__ = ["AssociationConfig", "LandmarkMap", "TrackAssociation"]


class LandmarkMap(Protocol):
    """What the association needs from an estimator (EKF-SLAM or FastSLAM)."""

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose ``(3,)`` and its covariance ``(3, 3)``."""
        ...

    def nis(self, lids: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """NIS ``(K,)`` of pixel ``uv (2,)`` against landmarks ``lids (K,)`` (inf behind)."""
        ...

    def landmark(self, lid: int) -> tuple[np.ndarray, np.ndarray]:
        """Landmark ``lid``'s mean ``(3,)`` and marginal covariance ``(3, 3)``."""
        ...


@dataclass(frozen=True)
class AssociationConfig:
    """Association gates and patience.

    Gates and patience of :class:`TrackAssociation` (gate probabilities are chi-square 2-dof
    quantiles of the pixel innovation).
    """

    gate_prob: float = 0.999
    merge_after: int = 3
    merge_prob: float = 0.99  # the joint test a track's sightings must pass to merge
    split_after: int = 3
    max_depth_sd: float = 0.1  # fast merges need landmarks localised this well (x distance)
    max_rays: int = 40
    hold: int = 10  # sightings a new track inside a known landmark's gate waits for a merge
    recent: int = 10  # frames: only a landmark updated this recently can take a new track
    object_height: float | None = None  # m; the inverse-depth prior from the box height
    rho: tuple[float, float] = (0.3, 0.5)  # inverse-depth prior (mean, sd), 1/m
    link_px: float = 0.06  # unknown association: fraction of the image width
    min_depth: float = 0.2  # m; a landmark closer than this to the camera is not matched
    size_tol: float = 0.3  # merge only when the box height is within this log-ratio of the
    # landmark's (box height x depth, px m, learnt at initialisation), when heights are known
    stale: int = 10  # frames after which an unseen pending track is forgotten


@dataclass
class _Pending:
    cls: int
    last_frame: int
    poses: list[np.ndarray] = field(default_factory=list)
    uv: list[np.ndarray] = field(default_factory=list)
    heights: list[float] = field(default_factory=list)


class TrackAssociation:
    """Per-frame association of tracked sightings to landmarks (see the module docstring).

    :meth:`frame` returns the updates ``(landmark ids, uv)`` and the landmarks to start
    ``(landmark id, point in the robot frame (3,), covariance (3, 3))``; the caller applies them
    to its estimator, updates first. ``counters`` holds ``merged``, ``split``,
    ``landmarks_initialised``, ``gated``, ``ambiguous`` and ``held_for_init``;
    ``labels`` the landmark each sighting updated (-1: none).
    """

    def __init__(
        self, model: PinholePixelModel, n_sightings: int, config: AssociationConfig | None = None
    ) -> None:
        self.model, self.cfg = model, config or AssociationConfig()
        self.gate = float(chi2.ppf(self.cfg.gate_prob, 2))
        self.track_lid: dict[int, int] = {}
        self.lid_cls: dict[int, int] = {}
        self.lid_size: dict[int, float] = {}  # box height x depth (px m) per landmark
        self.lid_last: dict[int, int] = {}  # frame each landmark was last updated in
        self.reject: dict[int, int] = {}
        self.pending: dict[int, _Pending] = {}
        self.counters: Counter[str] = Counter()
        self.labels = np.full(n_sightings, -1, dtype=np.int64)
        self.events: list[tuple[int, str, int, int]] = []  # (frame, kind, track, landmark)
        self._next_lid = 0
        self._next_pseudo = -2
        self._last: dict[int, tuple[int, int, np.ndarray]] = {}  # pseudo id -> (frame, cls, uv)

    # -- unknown association: link id-less sightings frame to frame -------------------------
    def _link(self, k: int, idx: np.ndarray, cls: np.ndarray, uv: np.ndarray) -> np.ndarray:
        tracks = np.empty(len(idx), dtype=np.int64)
        lim = self.cfg.link_px * self.model.camera.size[0]
        used: set[int] = set()
        for n in range(len(idx)):
            best, bd = None, lim
            for t, (f, c, p) in self._last.items():
                if f == k - 1 and c == cls[n] and t not in used:
                    d = float(np.hypot(*(uv[n] - p)))
                    if d < bd:
                        best, bd = t, d
            if best is None:
                best = self._next_pseudo
                self._next_pseudo -= 1
            used.add(best)
            tracks[n] = best
        self._last = {int(t): (k, int(c), p) for t, c, p in zip(tracks, cls, uv, strict=True)}
        return tracks

    # -- the frame --------------------------------------------------------------------------
    def frame(
        self,
        k: int,
        est: LandmarkMap,
        idx: np.ndarray,
        track: np.ndarray,
        cls: np.ndarray,
        uv: np.ndarray,
        box_height: np.ndarray,
    ) -> tuple[list[tuple[int, np.ndarray]], list[tuple[object, ...]]]:
        """Associate frame ``k``'s sightings (log indices ``idx``); see the class docstring."""
        x, _ = est.estimate()
        for t in [t for t, q in self.pending.items() if q.last_frame < k - self.cfg.stale]:
            del self.pending[t]
        track = track.copy()
        unknown = track < 0
        if unknown.any():
            track[unknown] = self._link(k, idx[unknown], cls[unknown], uv[unknown])
        updates: list[tuple[int, np.ndarray]] = []
        starts: list[tuple[object, ...]] = []
        taken: set[int] = set()
        # mapped tracks first: they hold their landmarks this frame
        order = sorted(range(len(idx)), key=lambda n: int(track[n]) not in self.track_lid)
        for n in order:
            t, c, z = int(track[n]), int(cls[n]), uv[n]
            lid = self.track_lid.get(t)
            if lid is not None and self.lid_cls.get(lid) != c:
                # the id now shows another class: it moved to another object, split at once
                del self.track_lid[t]
                self.reject[t] = 0
                self.counters["split"] += 1
                self.counters["split_by_class"] += 1
                self.events.append((k, "split", t, lid))
                lid = None
            if lid is not None and lid not in taken:
                d2 = float(est.nis(np.array([lid]), z)[0])
                if d2 <= self.gate:
                    self.reject[t] = 0
                    taken.add(lid)
                    self.lid_last[lid] = k
                    updates.append((lid, z))
                    self.labels[idx[n]] = lid
                    continue
                self.counters["gated"] += 1
                self.reject[t] = self.reject.get(t, 0) + 1
                if self.reject[t] < self.cfg.split_after:
                    continue
                del self.track_lid[t]  # the id moved to another object: start over
                self.reject[t] = 0
                self.counters["split"] += 1
                self.events.append((k, "split", t, lid))
            p = self.pending.get(t)
            if p is not None and p.cls != c:  # the same for a track not mapped yet
                self.counters["split"] += 1
                self.counters["split_by_class"] += 1
                self.events.append((k, "split", t, -1))
                p = None
            if p is None:
                p = self.pending[t] = _Pending(c, k)
            p.last_frame = k
            self._pending_sighting(
                k, est, x, t, p, z, float(box_height[n]), taken, updates, starts, idx[n]
            )
        return updates, starts

    def _pending_sighting(
        self,
        k: int,
        est: LandmarkMap,
        x: np.ndarray,
        t: int,
        p: _Pending,
        z: np.ndarray,
        box_h: float,
        taken: set[int],
        updates: list[tuple[int, np.ndarray]],
        starts: list[tuple[object, ...]],
        i: int,
    ) -> None:
        p.poses.append(x.copy())
        p.uv.append(np.asarray(z, dtype=np.float64))
        p.heights.append(box_h)
        if len(p.poses) > self.cfg.max_rays:
            p.poses.pop(0)
            p.uv.pop(0)
            p.heights.pop(0)
        cand = np.array(
            [lid for lid, c in self.lid_cls.items() if c == p.cls and lid not in taken],
            dtype=np.int64,
        )
        # fast merge: a well-localised landmark of the right apparent size that every sighting
        # of the track fits (a pixel gate alone cannot tell objects along one ray apart)
        gated = cand[est.nis(cand, z) <= self.gate] if len(cand) else cand
        # ... and seen moments ago: a fragmented track. Re-identifying a landmark after a long
        # absence from its position alone merged distinct objects of one colour (measured)
        fast = [
            int(lid)
            for lid in gated
            if k - self.lid_last.get(int(lid), -(10**9)) <= self.cfg.recent
            and self._fits(est, int(lid), p, sized=True)
        ]
        need = 1 if t < -1 else self.cfg.merge_after
        if len(fast) == 1 and len(gated) == 1 and len(p.poses) >= need:
            self._merge(k, est, t, p, fast[0], z, taken, updates, i)
            return
        if len(p.poses) < need or (gated.size and len(p.poses) < self.cfg.hold):
            self.counters["held_for_merge"] += 1  # it may yet prove to be a known landmark
            return
        lid = self._next_lid
        self._next_lid += 1
        self.lid_cls[lid] = p.cls
        self.track_lid[t] = lid
        del self.pending[t]
        taken.add(lid)
        starts.append((lid, z, *self._rho_prior(box_h)))
        self.lid_last[lid] = k
        self.labels[i] = lid
        self.counters["landmarks_initialised"] += 1
        self.events.append((k, "initialised", t, lid))

    def _rho_prior(self, box_h: float) -> tuple[float, float]:
        """The inverse-depth prior of a new landmark.

        Inverse-depth prior ``(mean, sd)`` 1/m: from the box height when the object's
        height is known (delta method on ``1 / depth``), else ``config.rho``.
        """
        if self.cfg.object_height is None or not np.isfinite(box_h) or box_h <= 2:
            return self.cfg.rho
        sig = float(np.sqrt(self.model.R[0, 0]))
        d, var = depth_from_height(
            np.array([box_h]), self.cfg.object_height, self.model.camera.K[1, 1], sig
        )
        return 1.0 / float(d[0]), float(np.sqrt(var[0])) / float(d[0]) ** 2

    def learn_sizes(self, est: LandmarkMap, lids: np.ndarray, heights: np.ndarray) -> None:
        """Record each landmark's apparent size (box height x depth) once it is localised."""
        x, _ = est.estimate()
        for lid, h in zip(lids, heights, strict=True):
            if not np.isfinite(h) or np.isfinite(self.lid_size.get(int(lid), np.nan)):
                continue
            m, Pm = est.landmark(int(lid))
            dist = float(np.linalg.norm(m[:2] - x[:2]))
            if (
                np.all(np.isfinite(m))
                and np.sqrt(np.max(np.linalg.eigvalsh(Pm))) <= self.cfg.max_depth_sd * dist
            ):
                self.lid_size[int(lid)] = float(h * self.model.depth(x, m)[0])

    def _merge(
        self,
        k: int,
        est: LandmarkMap,
        t: int,
        p: _Pending,
        lid: int,
        z: np.ndarray,
        taken: set[int],
        updates: list[tuple[int, np.ndarray]],
        i: int,
    ) -> None:
        self.track_lid[t] = lid
        del self.pending[t]
        taken.add(lid)
        self.lid_last[lid] = k
        updates.append((lid, z))
        self.labels[i] = lid
        self.counters["merged"] += 1
        self.events.append((k, "merged", t, lid))

    def _fits(self, est: LandmarkMap, lid: int, p: _Pending, sized: bool = False) -> bool:
        """Test whether a pending track is landmark ``lid``.

        Whether all of a pending track's sightings fit landmark ``lid`` (joint NIS at the
        poses they were seen from, under the landmark's and the current pose's uncertainty).
        With ``sized``, also require a well-localised landmark (depth standard deviation at most
        ``max_depth_sd`` of its distance); the boxes' heights must match its apparent size when
        both are known.
        """
        m, Pm = est.landmark(lid)
        if not (np.all(np.isfinite(m)) and np.all(np.isfinite(Pm))):
            return False  # an inverse-depth landmark still at (or beyond) infinity
        x, Px = est.estimate()
        size = self.lid_size.get(lid, np.nan)
        h = np.array(p.heights)
        if sized:
            dist = float(np.linalg.norm(m[:2] - x[:2]))
            if np.sqrt(np.max(np.linalg.eigvalsh(Pm))) > self.cfg.max_depth_sd * dist:
                return False
        if np.isfinite(size) and np.all(np.isfinite(h)) and len(h):
            depth = self.model.depth(np.array(p.poses), np.tile(m, (len(h), 1)))
            if np.any(depth <= 0) or abs(np.median(np.log(h * depth / size))) > self.cfg.size_tol:
                return False
        X = np.array(p.poses)
        L = np.tile(m, (len(X), 1))
        zh = self.model.predict(X, L)
        if not np.all(np.isfinite(zh)) or np.any(self.model.depth(X, L) < self.cfg.min_depth):
            return False
        Hx, Hm = self.model.jacobians(X, L)
        S = Hm @ Pm @ np.swapaxes(Hm, 1, 2) + Hx @ Px @ np.swapaxes(Hx, 1, 2) + self.model.R
        y = np.array(p.uv) - zh
        d2 = float(np.sum(np.einsum("ki,ki->k", y, np.linalg.solve(S, y[..., None])[..., 0])))
        return d2 <= float(chi2.ppf(self.cfg.merge_prob, 2 * len(X)))
