"""Model-based tracking of a polyhedral model: moving edges + KLT, robust Gauss-Newton on SE(3).

The permissive counterpart of ViSP's ``vpMbEdgeKltTracker`` for ``.cao`` face models:

- **visibility**: a face is visible when it faces the camera; an edge when one of its faces
  is; each edge sample is then ray-tested against every visible face (hidden samples dropped);
- **moving edges**: samples every ``edge_step_px`` along each visible edge search
  ``+-edge_range_px`` along the edge's image normal for the strongest gradient across it
  (sub-pixel by a parabola; the contrast sign seen on that edge in the last frame is
  preferred, as ViSP's contrast test); residual: the found point's distance to the projected
  edge line;
- **KLT**: corners on the visible faces, tracked by pyramidal Lucas-Kanade with a
  forward-backward check, their 3-D points from the face planes at the pose they were seen in;
- **pose**: Gauss-Newton on ``camera_T_object <- exp(xi) camera_T_object`` (left, camera
  frame) over both residuals with Tukey weights (scale from the MAD); a KLT-only solve first
  predicts the pose the edges are searched from;
- **quality**: the fraction of edge samples that found an edge the fit kept (Tukey weight >=
  0.5); below ``min_quality`` (or fewer than ``min_edges`` kept) the target is **lost** (a
  single frame between half the threshold and the threshold is only ``questionable``);
- **re-initialisation**: ORB keypoints learnt on the visible faces at known poses (the first
  frame and keyframes added as the view changes), matched by Hamming distance with the ratio
  test, ``solvePnPRansac``, then one tracking step that must pass the quality test. Tried on
  every frame while lost.

Images with lens distortion are undistorted to the ideal pinhole of the same ``K`` first.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry import SE3
from robopercept.io.cao import CaoModel

__all__ = ["ModelTracker", "TrackResult", "TrackerConfig"]


@dataclass(frozen=True)
class TrackerConfig:
    """Parameters of :class:`ModelTracker` (pixels of the 640 x 480 class of image)."""

    edge_step_px: float = 5.0
    edge_range_px: int = 10
    edge_threshold: float = 4.0  # grey levels per pixel across the edge (after a sigma 0.8 blur)
    edge_margin_px: float = 3.0
    max_samples: int = 800
    klt_points: int = 150
    klt_min_distance: int = 7
    klt_window: int = 15
    klt_fb_px: float = 1.0
    klt_weight: float = 1.0
    iterations: int = 6
    min_quality: float = 0.35
    min_edges: int = 20
    orb_features: int = 800
    orb_fast_threshold: int = 7  # FAST's default 20 finds ~20 corners on plain painted blocks
    orb_ratio: float = 0.85
    reinit_min_inliers: int = 8
    keyframes: int = 8
    keyframe_angle_deg: float = 8.0
    keyframe_scale: float = 1.2

    def __post_init__(self) -> None:
        positive = {
            k: v
            for k, v in vars(self).items()
            if k not in ("orb_ratio", "klt_weight", "min_quality") and not v > 0
        }
        if positive:
            raise InvalidInputError(f"TrackerConfig: expected > 0, got {positive}")
        if not 0 < self.orb_ratio <= 1 or not 0 <= self.min_quality < 1 or self.klt_weight < 0:
            raise InvalidInputError(
                "TrackerConfig: expected 0 < orb_ratio <= 1, 0 <= min_quality < 1, "
                f"klt_weight >= 0; got {self.orb_ratio}, {self.min_quality}, {self.klt_weight}"
            )


@dataclass(frozen=True)
class TrackResult:
    """One frame's estimate.

    ``camera_T_object``; ``status`` ``ok`` (tracked), ``failed`` (lost: the pose is the last
    good one) or ``questionable`` (tracked on one frame of borderline quality, or an initial pose
    whose refinement failed); ``quality`` in [0, 1]; ``edges``/``points``: moving-edge samples and KLT points
    kept by the fit; ``rms_px``: their weighted residual RMS; ``cov (6, 6)``: covariance of the
    left perturbation (m, rad); ``reinitialised``: the pose came from ORB re-detection.
    """

    camera_T_object: SE3
    status: Status
    quality: float
    edges: int
    points: int
    rms_px: float
    cov: np.ndarray
    reinitialised: bool = False

    @property
    def lost(self) -> bool:
        """True when the target was not tracked in this frame."""
        return not self.status.usable


@dataclass
class _Keyframes:
    points: list[np.ndarray] = field(default_factory=list)  # (N, 3) object frame
    descriptors: list[np.ndarray] = field(default_factory=list)  # (N, 32) uint8
    centres: list[np.ndarray] = field(default_factory=list)  # camera centre, object frame


def _tukey(r: np.ndarray, floor: float) -> np.ndarray:
    """Tukey biweight of residual magnitudes ``r`` with a MAD scale (at least ``floor``)."""
    if len(r) == 0:
        return r
    s = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), floor)
    u = r / (4.685 * s)
    return np.where(np.abs(u) < 1, (1 - u * u) ** 2, 0.0)


class ModelTracker:
    """Track a ``.cao`` face model in a camera's images.

    Parameters
    ----------
    model : CaoModel
        Faces (from points or lines) of the object, in its own frame, m; normals point out.
    camera : PinholeCamera
        Intrinsics of the images (distortion is removed by resampling).
    config : TrackerConfig, optional
        Search, robustness and re-initialisation parameters.
    occluders : CaoModel, optional
        Faces in the same frame that hide parts of the model but are not tracked (for a block
        in a tower: the blocks around its neighbourhood, which cover the neighbours' faces).
    """

    def __init__(
        self,
        model: CaoModel,
        camera: PinholeCamera,
        config: TrackerConfig | None = None,
        occluders: CaoModel | None = None,
    ) -> None:
        import cv2

        if not isinstance(camera, PinholeCamera):
            raise InvalidInputError(
                f"ModelTracker: expected a PinholeCamera, got {type(camera).__name__}"
            )
        self.config = config or TrackerConfig()
        self.camera = camera
        polys = [np.asarray(p, float) for p in model.polygons()]
        if not polys:
            raise InvalidInputError("ModelTracker: the model has no faces")
        n_model = len(polys)
        if occluders is not None:
            polys += [np.asarray(p, float) for p in occluders.polygons()]
        kmax = max(len(p) for p in polys)
        if min(len(p) for p in polys) < 3:
            raise InvalidInputError("ModelTracker: a face has fewer than 3 points")
        F = len(polys)
        self._verts = np.zeros((F, kmax, 3))
        self._nvert = np.array([len(p) for p in polys])
        normals = np.zeros((F, 3))
        for f, p in enumerate(polys):
            self._verts[f, : len(p)] = p
            self._verts[f, len(p) :] = p[-1]  # pad with the last vertex (zero-length edges)
            q = np.roll(p, -1, axis=0)
            n = np.cross(p, q).sum(0)  # Newell
            normals[f] = n / max(np.linalg.norm(n), 1e-300)
        self._normals = normals
        self._d = np.einsum("fj,fj->f", normals, self._verts[:, 0])
        self._model = np.arange(F) < n_model
        # edges with the faces they bound (an edge shared by two faces of one solid is one edge)
        key: dict[tuple, int] = {}
        ends: list[tuple[np.ndarray, np.ndarray]] = []
        faces_of: list[list[int]] = []
        for f, p in enumerate(polys[:n_model]):
            for a, b in zip(p, np.roll(p, -1, axis=0), strict=True):
                ka, kb = tuple(np.round(a, 7)), tuple(np.round(b, 7))
                k = (ka, kb) if ka <= kb else (kb, ka)
                if k not in key:
                    key[k] = len(ends)
                    ends.append((a, b) if ka <= kb else (b, a))
                    faces_of.append([])
                faces_of[key[k]].append(f)
        self._ea = np.array([e[0] for e in ends])
        self._eb = np.array([e[1] for e in ends])
        E = len(ends)
        self._eface = np.full((E, 2), -1)
        for e, fs in enumerate(faces_of):
            self._eface[e, : min(2, len(fs))] = fs[:2]
        self._polarity = np.zeros(E)  # contrast sign last seen on each edge (0: unknown)
        K = camera.K
        self._f = np.array([K[0, 0], K[1, 1]])
        self._c = np.array([K[0, 2], K[1, 2]])
        self._pose: np.ndarray | None = None
        self._lost = True
        self._weak = False
        self._prev: np.ndarray | None = None
        self._kpts = np.zeros((0, 2), np.float32)
        self._kX = np.zeros((0, 3))
        self._kf = _Keyframes()
        self._orb = cv2.ORB_create(
            nfeatures=self.config.orb_features, fastThreshold=self.config.orb_fast_threshold
        )
        self._last = np.eye(4)

    # -------------------------------------------------------------------------------- public
    @property
    def pose(self) -> SE3 | None:
        """The last tracked ``camera_T_object`` (None before :meth:`init`)."""
        return None if self._pose is None else SE3.from_matrix(self._pose, orthonormalize=True)

    def init(self, image: np.ndarray, camera_T_object: SE3, learn: bool = True) -> TrackResult:
        """Start tracking at a known pose, refined on ``image``; learn ORB keypoints there.

        When the refinement fails the quality test, tracking still starts from the given pose
        (the caller vouches for it) and the result is ``questionable``.
        """
        gray = self._gray(image)
        self._pose = camera_T_object.as_matrix().copy()
        self._polarity[:] = 0
        self._kpts = np.zeros((0, 2), np.float32)
        self._kX = np.zeros((0, 3))
        self._prev = None
        res = self._step(gray, use_klt=False, init=True)
        if res.lost:
            self._lost = False
            self._reseed(gray, self._pose, None, np.zeros(0))
            self._prev = gray
            res = replace(res, status=Status.QUESTIONABLE)
        if learn:
            self._learn(gray, self._pose)
        return res

    def visible_edges(self, camera_T_object: SE3) -> np.ndarray:
        """Image segments ``(E, 2, 2)`` px of the model edges visible at a pose (for drawing).

        An edge is drawn whole when any of its samples is visible (ideal pinhole pixels; the
        tracker works on undistorted images).
        """
        T = camera_T_object.as_matrix()
        _, eid = self._samples(T)
        ids = np.unique(eid)
        ua, _ = self._project(T, self._ea[ids])
        ub, _ = self._project(T, self._eb[ids])
        return np.stack([ua, ub], axis=1)

    def edge_residuals(self, image: np.ndarray, camera_T_object: SE3) -> tuple[np.ndarray, int]:
        """Distances (px) from the model's visible edges at a pose to the image's edges.

        A pose check without fitting: each visible edge sample searches ``edge_range_px``
        along its normal; returns the found samples' absolute distances ``(F,)`` and the
        number of samples searched (the rest found no edge).
        """
        T = camera_T_object.as_matrix()
        grads = self._gradients(self._gray(image))
        X, nrm, m, _, _, total = self._search(grads, T, self.config.edge_range_px, self._samples(T))
        u, _ = self._project(T, X)
        return np.abs(np.einsum("ij,ij->i", nrm, m - u)), total

    def learn(self, image: np.ndarray, camera_T_object: SE3) -> int:
        """Add the ORB keypoints seen on the model's visible faces at a known pose; their count."""
        return self._learn(self._gray(image), camera_T_object.as_matrix())

    def track(self, image: np.ndarray) -> TrackResult:
        """Track into the next frame (re-initialising by ORB when the target was lost)."""
        if self._pose is None:
            raise InvalidInputError("ModelTracker.track: call init() with a starting pose first")
        gray = self._gray(image)
        if self._lost:
            return self._reinit(gray)
        res = self._step(gray, use_klt=True)
        if not res.lost:
            self._maybe_keyframe(gray)
        return res

    def reinitialise(self, image: np.ndarray) -> TrackResult:
        """Look for the target by ORB matching and restart tracking when found."""
        return self._reinit(self._gray(image))

    # ------------------------------------------------------------------------------ geometry
    def _gray(self, image: np.ndarray) -> np.ndarray:
        import cv2

        img = np.asarray(image)
        if img.ndim not in (2, 3) or img.dtype != np.uint8:
            raise InvalidInputError(
                f"ModelTracker: expected a uint8 grey or BGR image, got {img.dtype} {img.shape}"
            )
        if (img.shape[1], img.shape[0]) != tuple(self.camera.size):
            raise InvalidInputError(
                f"ModelTracker: image is {img.shape[1]}x{img.shape[0]}, "
                f"the camera {self.camera.size[0]}x{self.camera.size[1]}"
            )
        g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img
        return self.camera.undistort_image(g) if self.camera.has_distortion else g

    def _project(self, T: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Xc = X @ T[:3, :3].T + T[:3, 3]
        z = np.maximum(Xc[:, 2], 1e-9)
        return Xc[:, :2] / z[:, None] * self._f + self._c, Xc

    def _front(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Visible-facing faces and the camera centre in the object frame."""
        c = -T[:3, :3].T @ T[:3, 3]
        return self._normals @ c - self._d > 1e-9, c

    def _surface(
        self, T: np.ndarray, uv: np.ndarray, skip: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The nearest visible-facing face at pixels ``uv (N, 2)``: its depth (m) and index.

        Depth is inf and the index -1 where no face covers the pixel; ``skip (N, 2)`` faces are
        ignored per pixel. Faces are culled by their image bounding boxes first, so the exact
        point-in-polygon and plane-depth tests run only on the few candidate pairs.
        """
        N = len(uv)
        zbest, fbest = np.full(N, np.inf), np.full(N, -1)
        front, _ = self._front(T)
        fi = np.flatnonzero(front)
        if len(fi) == 0 or N == 0:
            return zbest, fbest
        Vc = self._verts[fi] @ T[:3, :3].T + T[:3, 3]  # (F, K, 3) camera frame
        okf = np.all(Vc[..., 2] > 1e-4, axis=1)  # faces reaching behind the camera are skipped
        fi, Vc = fi[okf], Vc[okf]
        P = Vc[..., :2] / Vc[..., 2:3] * self._f + self._c  # (F, K, 2)
        lo, hi = P.min(1), P.max(1)
        inb = np.all((uv[:, None, :] >= lo[None] - 0.5) & (uv[:, None, :] <= hi[None] + 0.5), 2)
        i, j = np.nonzero(inb)
        if skip is not None:
            keep = (fi[j] != skip[i, 0]) & (fi[j] != skip[i, 1])
            i, j = i[keep], j[keep]
        if len(i) == 0:
            return zbest, fbest
        e = np.roll(P, -1, axis=1) - P  # (F, K, 2)
        w = uv[i][:, None, :] - P[j]  # (M, K, 2)
        cr = e[j, :, 0] * w[..., 1] - e[j, :, 1] * w[..., 0]
        cr /= np.linalg.norm(e[j], axis=2) + 1e-12
        inside = np.all(cr >= -1e-3, axis=1) | np.all(cr <= 1e-3, axis=1)
        i, j = i[inside], j[inside]
        # depth of the face plane along each pixel's ray (ray = (x, y, 1) in the camera frame)
        n_c = self._normals[fi[j]] @ T[:3, :3].T
        d_c = np.einsum("mj,mj->m", n_c, Vc[j, 0])
        ray = np.c_[(uv[i] - self._c) / self._f, np.ones(len(i))]
        with np.errstate(divide="ignore", invalid="ignore"):
            z = d_c / np.einsum("mj,mj->m", n_c, ray)
        ok = np.isfinite(z) & (z > 0)
        i, j, z = i[ok], j[ok], z[ok]
        if len(i) == 0:
            return zbest, fbest
        order = np.lexsort((z, i))  # per pixel, nearest first
        i, j, z = i[order], j[order], z[order]
        first = np.r_[True, i[1:] != i[:-1]]
        zbest[i[first]] = z[first]
        fbest[i[first]] = fi[j[first]]
        return zbest, fbest

    def _samples(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Visible edge samples at pose ``T``: 3-D points ``(S, 3)`` and their edge ids."""
        cfg = self.config
        front, _ = self._front(T)
        ef = self._eface
        vis = (front[ef[:, 0]] & (ef[:, 0] >= 0)) | (
            (ef[:, 1] >= 0) & front[np.maximum(ef[:, 1], 0)]
        )
        # an edge between two coplanar visible faces shows no edge
        both = (ef[:, 1] >= 0) & front[ef[:, 0]] & front[np.maximum(ef[:, 1], 0)]
        same = both & (
            np.einsum("ej,ej->e", self._normals[ef[:, 0]], self._normals[np.maximum(ef[:, 1], 0)])
            > 0.999
        )
        ids = np.flatnonzero(vis & ~same)
        if len(ids) == 0:
            return np.zeros((0, 3)), np.zeros(0, int)
        A, B = self._ea[ids], self._eb[ids]
        ua, Ac = self._project(T, A)
        ub, Bc = self._project(T, B)
        L = np.linalg.norm(ub - ua, axis=1)
        L[(Ac[:, 2] < 1e-3) | (Bc[:, 2] < 1e-3)] = 0  # edges reaching behind the camera
        n = np.floor((L - 2 * cfg.edge_margin_px) / cfg.edge_step_px).astype(int) + 1
        n = np.where(2 * cfg.edge_margin_px + 1 < L, np.maximum(n, 1), 0)
        eid = np.repeat(np.arange(len(ids)), n)
        if len(eid) == 0:
            return np.zeros((0, 3)), np.zeros(0, int)
        first = np.repeat(np.cumsum(n) - n, n)
        j = np.arange(len(eid)) - first
        # image-space fractions along the edge, mapped to 3-D by the perspective division
        span = np.maximum(L - 2 * cfg.edge_margin_px, 0)
        s = (cfg.edge_margin_px + (j + 0.5) * span[eid] / n[eid]) / np.maximum(L[eid], 1e-9)
        za, zb = Ac[eid, 2], Bc[eid, 2]
        t = s * za / (s * za + (1 - s) * zb)
        X = A[eid] + t[:, None] * (B[eid] - A[eid])
        us, Xc = self._project(T, X)
        # samples whose search would leave the image are dropped; beyond max_samples, an even
        # subset is kept (the cost is linear in them, the accuracy saturates)
        W, H = self.camera.size
        m = cfg.edge_range_px + 2
        keep = np.flatnonzero(np.all((us > m) & (us < np.array([W, H]) - m), axis=1))
        if len(keep) > cfg.max_samples:
            keep = keep[np.linspace(0, len(keep) - 1, cfg.max_samples).round().astype(int)]
        X, us, Xc, eid = X[keep], us[keep], Xc[keep], eid[keep]
        # hidden samples: some other visible face is in front of them
        zf, _ = self._surface(T, us, skip=self._eface[ids[eid]])
        seen = zf > Xc[:, 2] - 5e-4
        return X[seen], ids[eid][seen]

    def _face_mask(self, T: np.ndarray, erode: int) -> np.ndarray:
        import cv2

        front, _ = self._front(T)
        W, H = self.camera.size
        mask = np.zeros((H, W), np.uint8)
        for f in np.flatnonzero(front & self._model):
            uv, Xc = self._project(T, self._verts[f, : self._nvert[f]])
            if np.any(Xc[:, 2] <= 1e-3):
                continue
            cv2.fillConvexPoly(mask, np.round(uv * 16).astype(np.int32), 255, cv2.LINE_8, 4)
        if erode > 0:
            mask = cv2.erode(mask, np.ones((2 * erode + 1, 2 * erode + 1), np.uint8))
        return mask

    def _backproject(self, T: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """3-D model points ``(N, 3)`` seen at pixels ``uv`` and which pixels hit the model."""
        z, face = self._surface(T, uv)
        ok = (face >= 0) & self._model[np.maximum(face, 0)]
        z = np.where(ok, z, 1.0)
        Xc = np.c_[(uv - self._c) / self._f * z[:, None], z]
        return (Xc - T[:3, 3]) @ T[:3, :3], ok

    # -------------------------------------------------------------------------------- fitting
    def _gradients(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import cv2

        g = cv2.GaussianBlur(gray, (5, 5), 0.8).astype(np.float32)
        gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
        gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
        return gx, gy

    def _search(
        self,
        grads: tuple[np.ndarray, np.ndarray],
        T: np.ndarray,
        R: int,
        samples: tuple[np.ndarray, np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """Moving-edge search from pose ``T`` at the visible ``samples`` (3-D points, edge ids).

        Returns the found samples' 3-D points, image normals, found image points, edge ids and
        contrast signs, and the number of samples searched.
        """
        import cv2

        cfg = self.config
        X, eid = samples
        uv, _ = self._project(T, X)
        ua, _ = self._project(T, self._ea[eid])
        ub, _ = self._project(T, self._eb[eid])
        d = ub - ua
        d /= np.maximum(np.linalg.norm(d, axis=1), 1e-9)[:, None]
        nrm = np.stack([-d[:, 1], d[:, 0]], 1)
        W, H = self.camera.size
        inside = np.all((uv > R + 1) & (uv < np.array([W, H]) - R - 2), axis=1)
        X, nrm, eid, uv = X[inside], nrm[inside], eid[inside], uv[inside]
        total = len(X)
        if total == 0:
            return X, nrm, uv, eid, np.zeros(0), 0
        k = np.arange(-R, R + 1, dtype=np.float32)
        mx = (uv[:, 0:1] + k[None] * nrm[:, 0:1]).astype(np.float32)
        my = (uv[:, 1:2] + k[None] * nrm[:, 1:2]).astype(np.float32)
        gx = cv2.remap(grads[0], mx, my, cv2.INTER_LINEAR)
        gy = cv2.remap(grads[1], mx, my, cv2.INTER_LINEAR)
        resp = gx * nrm[:, 0:1] + gy * nrm[:, 1:2]  # signed contrast across the edge
        mag = np.abs(resp)
        pol = self._polarity[eid][:, None]
        score = mag * np.where((pol == 0) | (np.sign(resp) == pol), 1.0, 0.3)
        score *= 1.0 - 0.3 * (k[None] / R) ** 2
        # only local maxima along the normal count as edges
        lm = np.zeros_like(mag, bool)
        lm[:, 1:-1] = (mag[:, 1:-1] >= mag[:, :-2]) & (mag[:, 1:-1] >= mag[:, 2:])
        score = np.where(lm, score, 0.0)
        j = np.argmax(score, axis=1)
        rows = np.arange(total)
        found = (score[rows, j] > 0) & (mag[rows, j] >= cfg.edge_threshold)
        off = self._subpixel(resp, j, R)
        # a seam or chamfer between two faces is a thin dark line: a gradient of the opposite
        # sign just beside the strongest one (falling then rising along the normal); the edge
        # is the line's centre. A thin bright strip (a face seen at a grazing angle) has its
        # own two model edges and is left alone.
        sgn = np.sign(resp[rows, j])
        best = mag[rows, j]
        mid = off.copy()
        gap = np.full(total, np.inf)
        for d in (-4, -3, -2, -1, 1, 2, 3, 4):
            jd = j + d
            okd = (jd >= 1) & (jd <= 2 * R - 1)
            jd = np.clip(jd, 1, 2 * R - 1)
            v = resp[rows, jd]
            dark = (sgn < 0) if d > 0 else (sgn > 0)  # falling before rising
            ext = lm[rows, jd] & (np.sign(v) == -sgn) & (np.abs(v) >= 0.5 * best) & okd & dark
            better = ext & (abs(d) < gap)
            if better.any():
                o = self._subpixel(resp, jd, R)
                mid = np.where(better, 0.5 * (off + o), mid)
                gap = np.where(better, abs(d), gap)
        m = uv + mid[:, None] * nrm
        f = found
        return X[f], nrm[f], m[f], eid[f], np.sign(resp[rows, j])[f], total

    @staticmethod
    def _subpixel(resp: np.ndarray, j: np.ndarray, R: int) -> np.ndarray:
        """Offsets (px) of the extrema at columns ``j`` of ``resp``, refined by a parabola."""
        rows = np.arange(len(j))
        jj = np.clip(j, 1, 2 * R - 1)
        mag = np.abs(resp)
        a, b, c = mag[rows, jj - 1], mag[rows, jj], mag[rows, jj + 1]
        den = a - 2 * b + c
        sub = np.where(np.abs(den) > 1e-6, 0.5 * (a - c) / np.where(den == 0, 1, den), 0.0)
        return (jj - R) + np.clip(sub, -0.5, 0.5)

    def _solve(
        self,
        T: np.ndarray,
        me: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        klt: tuple[np.ndarray, np.ndarray] | None,
        iterations: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """Robust Gauss-Newton; returns the pose, ME and KLT weights, ``J^T W J`` and the RMS."""
        T = T.copy()
        wm = np.zeros(0) if me is None else np.ones(len(me[0]))
        wk = np.zeros(0) if klt is None else np.ones(len(klt[0]))
        H = np.eye(6) * 1e-9
        rms = float("nan")
        for _ in range(iterations):
            rows, res, wts = [], [], []
            if me is not None and len(me[0]):
                X, nrm, m = me
                u, Xc = self._project(T, X)
                r = np.einsum("ij,ij->i", nrm, m - u)
                Jp = self._jac(Xc)  # (S, 2, 6)
                J = -(nrm[:, 0:1] * Jp[:, 0] + nrm[:, 1:2] * Jp[:, 1])
                wm = _tukey(r, 0.5)
                rows.append(J)
                res.append(r)
                wts.append(wm)
            if klt is not None and len(klt[0]):
                X, m = klt
                u, Xc = self._project(T, X)
                r2 = m - u
                Jp = -self._jac(Xc)
                wk = _tukey(np.linalg.norm(r2, axis=1), 0.5) * self.config.klt_weight
                rows.append(Jp.reshape(-1, 6))
                res.append(r2.ravel())
                wts.append(np.repeat(wk, 2))
            if not rows:
                break
            J = np.concatenate(rows)
            r = np.concatenate(res)
            w = np.concatenate(wts)
            H = J.T @ (J * w[:, None])
            g = J.T @ (w * r)
            sw = float(w.sum())
            rms = float(np.sqrt((w * r * r).sum() / sw)) if sw > 0 else float("nan")
            try:
                delta = -np.linalg.solve(H + np.eye(6) * 1e-6 * np.trace(H) / 6, g)
            except np.linalg.LinAlgError:
                break
            T = SE3.exp(delta).as_matrix() @ T
            if np.linalg.norm(delta[:3]) < 1e-5 and np.linalg.norm(delta[3:]) < 5e-5:
                break
        return T, wm, wk, H, rms

    def _jac(self, Xc: np.ndarray) -> np.ndarray:
        """Jacobian ``d uv / d xi (N, 2, 6)`` for the left perturbation of camera-frame points."""
        z = np.maximum(Xc[:, 2], 1e-9)
        x, y = Xc[:, 0] / z, Xc[:, 1] / z
        iz = 1.0 / z
        J = np.zeros((len(Xc), 2, 6))
        fx, fy = self._f
        J[:, 0, 0] = fx * iz
        J[:, 0, 2] = -fx * x * iz
        J[:, 0, 3] = -fx * x * y
        J[:, 0, 4] = fx * (1 + x * x)
        J[:, 0, 5] = -fx * y
        J[:, 1, 1] = fy * iz
        J[:, 1, 2] = -fy * y * iz
        J[:, 1, 3] = -fy * (1 + y * y)
        J[:, 1, 4] = fy * x * y
        J[:, 1, 5] = fy * x
        return J

    def _step(self, gray: np.ndarray, use_klt: bool, init: bool = False) -> TrackResult:
        """One frame: KLT prediction, then edge search and robust fit rounds.

        The search ranges shrink over the rounds (at initialisation: twice the range first).
        """
        import cv2

        cfg = self.config
        R = cfg.edge_range_px
        ranges = (R, R, max(4, R // 2)) if init else (R, max(4, R // 2))
        assert self._pose is not None
        T0 = self._pose
        klt = None
        if use_klt and self._prev is not None and len(self._kpts) >= 6:
            p1, st, _ = cv2.calcOpticalFlowPyrLK(
                self._prev,
                gray,
                self._kpts,
                None,
                winSize=(cfg.klt_window, cfg.klt_window),
                maxLevel=3,
            )
            p0, st2, _ = cv2.calcOpticalFlowPyrLK(
                gray, self._prev, p1, None, winSize=(cfg.klt_window, cfg.klt_window), maxLevel=3
            )
            fb = np.linalg.norm(p0 - self._kpts, axis=1)
            ok = (st.ravel() == 1) & (st2.ravel() == 1) & (fb < cfg.klt_fb_px)
            if ok.sum() >= 6:
                klt = (self._kX[ok], p1[ok].astype(np.float64))
                T0, _, _, _, _ = self._solve(T0, None, klt, 4)
        grads = self._gradients(gray)
        T = T0
        samples = self._samples(T)
        for rr in ranges:
            Xs, nrm, m, eid, sign, total = self._search(grads, T, rr, samples)
            T, wm, wk, H, rms = self._solve(T, (Xs, nrm, m), klt, cfg.iterations)
        kept = wm >= 0.5
        quality = float(kept.sum() / total) if total else 0.0
        sound = bool(np.all(np.isfinite(T)) and int(kept.sum()) >= cfg.min_edges and T[2, 3] > 0)
        # one frame of borderline quality (at least half the threshold) after a good one is
        # reported questionable and kept: the loss needs two such frames in a row, or one
        # clearly bad one (an occluder drops the quality to ~0 at once)
        weak = sound and not init and cfg.min_quality / 2 <= quality < cfg.min_quality
        weak = weak and not self._weak
        self._weak = weak
        ok = sound and (quality >= cfg.min_quality or weak)
        try:
            cov = np.linalg.inv(H) * (rms * rms if np.isfinite(rms) else 1.0)
        except np.linalg.LinAlgError:
            cov = np.full((6, 6), np.nan)
        if not ok:
            self._lost = True
            pose = SE3.from_matrix(self._pose, orthonormalize=True)
            return TrackResult(pose, Status.FAILED, quality, int(kept.sum()), 0, rms, cov)
        self._lost = False
        self._pose = T
        # contrast signs of the edges for the next frame
        self._polarity[:] = 0
        if kept.any():
            np.add.at(self._polarity, eid[kept], sign[kept])
            self._polarity = np.sign(self._polarity)
        self._reseed(gray, T, klt, wk)
        self._prev = gray
        return TrackResult(
            SE3.from_matrix(T, orthonormalize=True),
            Status.QUESTIONABLE if weak else Status.OK,
            quality,
            int(kept.sum()),
            int((wk >= 0.5).sum()),
            rms,
            cov,
        )

    def _reseed(
        self,
        gray: np.ndarray,
        T: np.ndarray,
        klt: tuple[np.ndarray, np.ndarray] | None,
        wk: np.ndarray,
    ) -> None:
        """Keep the KLT inliers; add corners on the visible faces when fewer than half remain."""
        import cv2

        cfg = self.config
        if klt is not None and len(wk):
            keep = wk >= 0.5
            pts, X = klt[1][keep].astype(np.float32), klt[0][keep]
        else:
            pts, X = np.zeros((0, 2), np.float32), np.zeros((0, 3))
        if len(pts) < cfg.klt_points // 2:
            mask = self._face_mask(T, erode=3)
            for p in pts:
                cv2.circle(mask, (int(p[0]), int(p[1])), cfg.klt_min_distance, 0, -1)
            want = cfg.klt_points - len(pts)
            c = cv2.goodFeaturesToTrack(gray, want, 0.01, cfg.klt_min_distance, mask=mask)
            if c is not None:
                c = c.reshape(-1, 2)
                Xn, hit = self._backproject(T, c.astype(np.float64))
                pts = np.concatenate([pts, c[hit].astype(np.float32)])
                X = np.concatenate([X, Xn[hit]])
        self._kpts, self._kX = pts.reshape(-1, 2).astype(np.float32), X.reshape(-1, 3)

    # ------------------------------------------------------------------------- re-detection
    def _learn(self, gray: np.ndarray, T: np.ndarray) -> int:
        mask = self._face_mask(T, erode=2)
        kps, desc = self._orb.detectAndCompute(gray, mask)
        if desc is None or not kps:
            return 0
        uv = np.array([k.pt for k in kps], np.float64)
        X, hit = self._backproject(T, uv)
        if not hit.any():
            return 0
        kf = self._kf
        if len(kf.points) >= self.config.keyframes:  # keep the first view, drop the oldest other
            for lst in (kf.points, kf.descriptors, kf.centres):
                del lst[1]
        kf.points.append(X[hit])
        kf.descriptors.append(desc[hit])
        kf.centres.append(-T[:3, :3].T @ T[:3, 3])
        return int(hit.sum())

    def _maybe_keyframe(self, gray: np.ndarray) -> None:
        assert self._pose is not None
        if not self._kf.centres:
            self._learn(gray, self._pose)
            return
        c = -self._pose[:3, :3].T @ self._pose[:3, 3]
        C = np.array(self._kf.centres)
        nc, nC = np.linalg.norm(c), np.linalg.norm(C, axis=1)
        cosang = (C @ c) / np.maximum(nc * nC, 1e-12)
        ratio = np.maximum(nc / np.maximum(nC, 1e-12), nC / max(nc, 1e-12))
        near = (cosang > np.cos(np.deg2rad(self.config.keyframe_angle_deg))) & (
            ratio < self.config.keyframe_scale
        )
        if not near.any():
            self._learn(gray, self._pose)

    def _reinit(self, gray: np.ndarray) -> TrackResult:
        import cv2

        cfg = self.config
        fail = TrackResult(
            SE3.from_matrix(self._pose, orthonormalize=True) if self._pose is not None else SE3(),
            Status.FAILED,
            0.0,
            0,
            0,
            float("nan"),
            np.full((6, 6), np.nan),
        )
        if not self._kf.descriptors:
            return fail
        kps, desc = self._orb.detectAndCompute(gray, None)
        if desc is None or len(kps) < cfg.reinit_min_inliers:
            return fail
        db = np.concatenate(self._kf.descriptors)
        P = np.concatenate(self._kf.points)
        matches = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(desc, db, k=2)
        pairs = [
            (m[0].queryIdx, m[0].trainIdx)
            for m in matches
            if len(m) == 2 and m[0].distance < cfg.orb_ratio * m[1].distance
        ]
        if len(pairs) < cfg.reinit_min_inliers:
            return fail
        q = np.array([kps[i].pt for i, _ in pairs], np.float64)
        X = P[[j for _, j in pairs]]
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            X,
            q,
            self.camera.K,
            None,
            iterationsCount=300,
            reprojectionError=3.0,
            confidence=0.999,
            flags=cv2.SOLVEPNP_EPNP,
        )
        if not ok or inl is None or len(inl) < cfg.reinit_min_inliers:
            return fail
        inl = inl.ravel()
        if not (np.isfinite(rvec).all() and np.isfinite(tvec).all()):
            return fail  # EPnP on a near-degenerate inlier set (seen: NaN with ok = True)
        r2, t2 = cv2.solvePnPRefineLM(X[inl], q[inl], self.camera.K, None, rvec.copy(), tvec.copy())
        if np.isfinite(r2).all() and np.isfinite(t2).all():
            rvec, tvec = r2, t2
        if tvec.ravel()[2] <= 0:
            return fail  # the model behind the camera
        saved = (self._pose, self._prev, self._kpts, self._kX, self._polarity.copy())
        self._pose = SE3.from_rt(rvec.ravel(), tvec.ravel()).as_matrix()
        self._polarity[:] = 0
        self._prev = None
        self._kpts, self._kX = np.zeros((0, 2), np.float32), np.zeros((0, 3))
        res = self._step(gray, use_klt=False, init=True)
        if res.lost:
            self._pose, self._prev, self._kpts, self._kX, self._polarity = saved
            self._lost = True
            return fail
        return TrackResult(
            res.camera_T_object,
            res.status,
            res.quality,
            res.edges,
            res.points,
            res.rms_px,
            res.cov,
            reinitialised=True,
        )
