"""A Jenga tower from instance masks: its pose, levels, slots, missing and pushed blocks.

Model-based, on the ideal (undistorted) image:

1. **Silhouette.** The union of the masks is fitted by the projection of a 76 x 76 mm box of
   unknown height (pose and height; robust least squares of the outline both ways, from 12
   starts over yaw and elevation). The silhouette alone trades elevation against height, so
   its distinct solutions are all kept as hypotheses.
2. **Blocks.** The nominal tower (three blocks per level, alternating direction) is rendered as
   an instance image (:func:`robopercept.pose.boxes.box_labels`, exact occlusion) for both
   level parities and one level more or less; masks are matched to blocks by IoU
   (Hungarian) and scored by the pixels that agree. The best hypotheses are refined by robust
   least squares of the blocks' projected outlines on the masks' *true* outlines (next to
   background or to a farther block; an occluded outline says nothing), and, since the
   tower is periodic and a fit can slip by one level, their discrete neighbours (a level more
   or less at the top or at the bottom) are tried until none agrees better.
3. **Missing blocks.** Blocks are removed one at a time while that makes the model agree with
   clearly more pixels (a missing front block shows the block behind it). A slot the model
   says would show fewer than ``min_visible_px`` pixels is ``unknown``.
4. **Pushes.** Each visible block slides along its length over +-40 mm; the push whose outline
   fits its mask's true outline best is kept when it is well defined (every push fitting
   about as well lies within ``push_tolerance_m``), else it is not measurable (None): a block
   pushed straight away from the camera only recedes into the face.

The tower frame: z up, origin at the centre of the tower's footprint on the table, level 0's
blocks along x, slot 0 at -y (odd levels: along y, slot 0 at -x), a block's push along its
own +x. A bare tower looks the same turned by 180 degrees (slot s <-> 2 - s): of the two, the
frame with the camera on its +x side is reported (unstable only when the camera looks along
y). Levels are numbered from 0 here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry import SE3, SO3
from robopercept.pose.boxes import box_corners, box_labels, box_window, undistort_labels

__all__ = ["BLOCK", "SlotState", "TowerFit", "fit_tower", "slot_pose"]

#: block size (length, width, height), m
BLOCK = (0.075, 0.025, 0.015)
#: gap between neighbouring blocks of a level, m
GAP = 0.0008


@dataclass(frozen=True)
class SlotState:
    """What the image says about one slot of the tower.

    ``state``: ``present``, ``missing`` or ``unknown`` (hidden); ``mask``: the input instance
    label assigned to it (None when none); ``iou`` of that mask with the model's prediction;
    ``push_m``: displacement along the block's length (None when not measurable or not
    present); ``visible_px``: the pixels the model predicts for it (ideal image).
    """

    level: int
    slot: int
    state: str
    mask: int | None
    iou: float
    push_m: float | None
    tower_T_block: SE3
    visible_px: int


@dataclass(frozen=True)
class TowerFit:
    """A fitted tower: ``camera_T_tower``, its ``levels``, one :class:`SlotState` per slot.

    ``silhouette_rms_px``: robust RMS of the silhouette fit; ``agreement``: fraction of the
    foreground pixels (observed or predicted) whose labels agree with the final model;
    ``outline_px``: median distance of the masks' true outlines to the fitted blocks'
    outlines (the reprojection error of the fit, px of the input image). ``base_visible`` /
    ``top_visible``: whether the image shows the tower ending there (where a level below the
    base / above the top would be seen, background is): False when the tower runs out of the
    image or the end is hidden. Without the base the levels below cannot be counted, so
    ``levels`` and the level numbers are a guess and ``status`` is questionable unless the
    caller gave ``levels``; without the top, ``levels`` counts the levels seen.
    """

    camera_T_tower: SE3
    levels: int
    slots: list[SlotState]
    status: Status
    silhouette_rms_px: float
    agreement: float
    outline_px: float = float("nan")
    base_visible: bool = True
    top_visible: bool = True

    def slot(self, level: int, slot: int) -> SlotState:
        """The state of ``(level, slot)`` (0-based)."""
        for s in self.slots:
            if s.level == level and s.slot == slot:
                return s
        raise InvalidInputError(f"no slot ({level}, {slot}) in a {self.levels}-level tower")

    def assignment(self) -> dict[int, tuple[int, int]]:
        """Input mask label -> ``(level, slot)`` of the blocks found."""
        return {s.mask: (s.level, s.slot) for s in self.slots if s.mask is not None}


def _rz(yaw: float) -> SE3:
    return SE3(SO3.exp([0.0, 0.0, yaw]), np.zeros(3))


def slot_pose(
    level: int, slot: int, push: float = 0.0, size: tuple[float, float, float] = BLOCK
) -> SE3:
    """``tower_T_block`` of a nominal block (pushed ``push`` m along its length)."""
    _, width, height = size
    off = (slot - 1) * (width + GAP)
    z = level * height + height / 2
    if level % 2 == 0:
        return SE3(SO3.identity(), np.array([push, off, z]))
    return SE3(SO3.exp([0.0, 0.0, np.pi / 2]), np.array([off, push, z]))


_RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _block_mats(keys: list, push: dict, blk: tuple) -> np.ndarray:
    """``tower_T_block (M, 4, 4)`` of the keys, as :func:`slot_pose` (vectorised)."""
    lv = np.array([k[0] for k in keys], np.int64).reshape(-1)
    sl = np.array([k[1] for k in keys], np.float64).reshape(-1)
    d = np.array([push.get(k, 0.0) for k in keys], np.float64).reshape(-1)
    off = (sl - 1) * (blk[1] + GAP)
    odd = lv % 2 == 1
    T = np.tile(np.eye(4), (len(lv), 1, 1))
    T[odd, :3, :3] = _RZ90
    T[:, 0, 3] = np.where(odd, off, d)
    T[:, 1, 3] = np.where(odd, d, off)
    T[:, 2, 3] = lv * blk[2] + blk[2] / 2
    return T


def _camera_T_blocks(cTt: SE3, keys: list, push: dict, blk: tuple) -> np.ndarray:
    return cTt.as_matrix() @ _block_mats(keys, push, blk)


# --- silhouette -------------------------------------------------------------------------------


def _box_hull(x: np.ndarray, K: np.ndarray, a: float) -> np.ndarray | None:
    import cv2

    R = SO3.exp(x[:3]).matrix
    h = max(float(x[6]), 1e-3)
    c = np.array([[sx * a, sy * a, z] for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, h)])
    pc = c @ R.T + x[3:6]
    if np.any(pc[:, 2] <= 0.01):
        return None
    uv = (pc[:, :2] / pc[:, 2:]) * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return uv[cv2.convexHull(uv.astype(np.float32), returnPoints=False)[:, 0]]


def _perimeter_samples(poly: np.ndarray, n: int) -> np.ndarray:
    """``n`` points spread evenly by arc length along a closed polygon ``(K, 2)``."""
    b = np.roll(poly, -1, axis=0)
    seg = np.linalg.norm(b - poly, axis=1)
    cum = np.r_[0.0, np.cumsum(seg)]
    s = (np.arange(n) + 0.5) / n * cum[-1]
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(poly) - 1)
    f = (s - cum[k]) / np.maximum(seg[k], 1e-12)
    return poly[k] + f[:, None] * (b[k] - poly[k])


def _silhouette_points(fg: np.ndarray, valid: np.ndarray, limit: int = 250) -> np.ndarray:
    import cv2

    cs, _ = cv2.findContours(fg.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pts = np.concatenate([c[:, 0] for c in cs]).astype(np.float64) if cs else np.zeros((0, 2))
    # drop points on the image's (or the undistorted image's) border: not the tower's outline
    inner = cv2.erode(valid.astype(np.uint8), np.ones((7, 7), np.uint8), borderValue=0) > 0
    pi = pts.astype(np.int64)
    pts = pts[inner[pi[:, 1], pi[:, 0]]]
    if len(pts) > limit:
        pts = pts[np.linspace(0, len(pts) - 1, limit).astype(np.int64)]
    return pts


def _look(yaw: float, elev: float, dist: float, h: float, ray: np.ndarray) -> SE3:
    """``camera_T_tower`` of an upright camera looking at the tower.

    At ``dist`` m from the tower's centre, azimuth ``yaw`` and elevation ``elev`` rad, with the
    centre on the image ray ``ray``.
    """
    c = np.array([0.0, 0.0, h / 2])
    eye = c + dist * np.array(
        [np.cos(elev) * np.cos(yaw), np.cos(elev) * np.sin(yaw), np.sin(elev)]
    )
    z = (c - eye) / np.linalg.norm(c - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack([x, y, z])  # tower_R_camera
    cTt = SE3(SO3.from_matrix(R.T), -(R.T @ eye))
    r = ray / np.linalg.norm(ray)
    axis = np.cross([0.0, 0.0, 1.0], r)
    ang = np.arctan2(np.linalg.norm(axis), r[2])
    turn = SO3.exp(axis / max(np.linalg.norm(axis), 1e-12) * ang)
    return SE3(turn, np.zeros(3)) @ cTt


def _fit_silhouette(
    fg: np.ndarray, valid: np.ndarray, K: np.ndarray, a: float, height: float | None
) -> list[tuple[float, SE3, float]]:
    """Box fits of the silhouette from 12 starts, best first, distinct solutions only.

    Each is (robust RMS px, ``camera_T_tower``, height m): the silhouette alone is ambiguous in
    elevation against height, so the block matching decides among them.
    """
    from scipy.optimize import least_squares

    pts = _silhouette_points(fg, valid)
    if len(pts) < 20:
        raise InvalidInputError("fit_tower: the masks' outline is too small to fit a tower")
    ys, xs = np.nonzero(fg)
    f = float(K[0, 0])
    ray = np.array([(xs.mean() - K[0, 2]) / f, (ys.mean() - K[1, 2]) / K[1, 1], 1.0])
    wpx, hpx = float(xs.max() - xs.min() + 1), float(ys.max() - ys.min() + 1)

    import cv2

    # distance to the outline, for the reverse term (the box's outline must lie on it)
    line = np.zeros(fg.shape, np.uint8)
    line[pts[:, 1].astype(np.int64), pts[:, 0].astype(np.int64)] = 1
    line = cv2.dilate(line, np.ones((3, 3), np.uint8))
    dt = cv2.distanceTransform(1 - line, cv2.DIST_L2, 3).astype(np.float32)
    inner = cv2.erode(valid.astype(np.uint8), np.ones((7, 7), np.uint8), borderValue=0)
    n_back = 64

    def res(x: np.ndarray) -> np.ndarray:
        if height is not None:
            x = np.r_[x, height]
        hull = _box_hull(x, K, a)
        if hull is None:
            return np.full(len(pts) + n_back, 1e3)
        fwd = _poly_dist(pts, hull[None])  # one polygon for every point
        q = _perimeter_samples(hull, n_back)
        qx = q[:, 0].astype(np.float32)[None]
        qy = q[:, 1].astype(np.float32)[None]
        back = cv2.remap(dt, qx, qy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
        # off the image (or the undistorted image) nothing can be checked
        ins = cv2.remap(inner.astype(np.float32), qx, qy, cv2.INTER_NEAREST, borderValue=0)[0]
        return np.r_[fwd, np.where(ins > 0, back, 0.0) * np.sqrt(len(pts) / n_back)]

    sols = []
    for yaw in np.deg2rad([15.0, 45.0, 75.0]):
        for elev in np.deg2rad([2.0, 15.0, 30.0, 45.0]):
            w = 2 * a * (abs(np.cos(yaw - np.pi / 4)) * np.sqrt(2))
            Z = f * w / wpx
            h0 = height or max(0.03, (hpx * Z / f - w * np.sin(elev)) / np.cos(elev))
            T = _look(yaw, elev, Z, h0, ray)
            x0 = np.r_[T.rotation.log(), T.translation]
            if height is None:
                x0 = np.r_[x0, h0]
            sol = least_squares(res, x0, loss="soft_l1", f_scale=2.0, x_scale="jac", max_nfev=300)
            x = sol.x if height is None else np.r_[sol.x, height]
            sols.append(
                (float(np.sqrt(2 * sol.cost / len(pts))), SE3(SO3.exp(x[:3]), x[3:6]), float(x[6]))
            )
    sols.sort(key=lambda c: c[0])
    out: list[tuple[float, SE3, float]] = []
    for c in sols:
        if all(
            abs(c[2] - o[2]) > 0.5 * BLOCK[2]
            or np.linalg.norm(c[1].translation - o[1].translation) > 0.01
            or abs(_elev(c[1]) - _elev(o[1])) > np.deg2rad(5)
            for o in out
        ):
            out.append(c)
    return out


def _elev(cTt: SE3) -> float:
    """Elevation of the camera over the tower's horizontal plane, rad."""
    c = cTt.inverse().translation
    return float(np.arctan2(c[2], np.hypot(c[0], c[1])))


# --- blocks -----------------------------------------------------------------------------------


@dataclass
class _Model:
    keys: list[tuple[int, int]]
    push: dict[tuple[int, int], float]
    #: blocks taken out (kept in ``keys`` so that every hypothesis numbers blocks alike)
    absent: frozenset[tuple[int, int]] = frozenset()

    def compact(self) -> _Model:
        """The same model without its absent blocks."""
        keys = [k for k in self.keys if k not in self.absent]
        return _Model(keys, {k: v for k, v in self.push.items() if k in keys})


def _render(
    cTt: SE3,
    model: _Model,
    K: np.ndarray,
    size: tuple[int, int],
    blk: tuple[float, float, float],
    roi: tuple[int, int, int, int] | None = None,
) -> np.ndarray:
    T = _camera_T_blocks(cTt, model.keys, model.push, blk)
    half = np.tile(np.array(blk) / 2, (len(T), 1))
    if model.absent:
        half[[k in model.absent for k in model.keys]] = 0.0
    if roi is not None:  # the window only, window-sized
        return box_window(T, half, K, roi)[0]
    return box_labels(T, half, K, size)[0]


def _confusion(obs: np.ndarray, lab: np.ndarray, n_obs: int, n_model: int) -> np.ndarray:
    """Pixel counts ``(n_obs + 1, n_model + 1)`` of observed label x model label."""
    M = n_model + 1
    return np.bincount((obs.ravel() * M + lab.ravel()), minlength=(n_obs + 1) * M).reshape(
        n_obs + 1, M
    )


def _match(obs: np.ndarray, n_obs: int, lab: np.ndarray, n_model: int) -> tuple:
    """Hungarian matching of observed labels to model labels by IoU (see :func:`_assign`)."""
    return _assign(_confusion(obs, lab, n_obs, n_model))


def _assign(C: np.ndarray) -> tuple:
    """Matching from a confusion matrix.

    Returns (pairs obs -> model, 1-based; IoU per pair; agreeing pixels; union foreground
    pixels; model areas (n_model + 1,)).
    """
    from scipy.optimize import linear_sum_assignment

    ao, am = C.sum(1), C.sum(0)
    inter = C[1:, 1:].astype(np.float64)
    iou = inter / np.maximum(ao[1:, None] + am[None, 1:] - inter, 1)
    pairs: dict[int, int] = {}
    ious: dict[int, float] = {}
    if inter.size:
        r, c = linear_sum_assignment(-iou)
        for i, j in zip(r, c, strict=True):
            if iou[i, j] >= 0.2:
                pairs[i + 1] = j + 1
                ious[i + 1] = float(iou[i, j])
    agree = sum(int(C[i, j]) for i, j in pairs.items())
    union = int(C.sum() - C[0, 0])
    return pairs, ious, agree, union, am


def _main_group(fg: np.ndarray) -> np.ndarray:
    """The masks' largest connected group (masks within 3 px joined): the tower.

    Other objects of the segmented class elsewhere in the image are ignored.
    """
    import cv2

    near = cv2.dilate(fg.astype(np.uint8), np.ones((7, 7), np.uint8))
    n, cc, stats, _ = cv2.connectedComponentsWithStats(near, connectivity=8)
    if n <= 2:
        return fg
    return fg & (cc == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA])))


def _edges(obs: np.ndarray, valid: np.ndarray, per_label: int = 50) -> tuple[np.ndarray, ...]:
    """Boundary points between labels, each owner's thinned to ``per_label``.

    Returns the ``(P, 2)`` midpoints of the pixel pairs, the owner label and the label on the
    other side.
    """
    pts, own, oth = [], [], []
    for dy, dx in ((0, 1), (1, 0)):
        A = obs[: obs.shape[0] - dy, : obs.shape[1] - dx]
        B = obs[dy:, dx:]
        ok = valid[: obs.shape[0] - dy, : obs.shape[1] - dx] & valid[dy:, dx:]
        e = (A != B) & ok
        yy, xx = np.nonzero(e)
        mid = np.c_[xx + dx / 2, yy + dy / 2].astype(np.float64)
        a, b = A[e], B[e]
        for o, t in ((a, b), (b, a)):
            keep = o > 0
            pts.append(mid[keep])
            own.append(o[keep])
            oth.append(t[keep])
    P, own, T = np.concatenate(pts), np.concatenate(own), np.concatenate(oth)
    order = np.argsort(own, kind="stable")
    P, own, T = P[order], own[order], T[order]
    _, start, count = np.unique(own, return_index=True, return_counts=True)
    keep = (
        np.concatenate(
            [
                s + np.linspace(0, c - 1, min(c, per_label)).astype(np.int64)
                for s, c in zip(start, count, strict=True)
            ]
        )
        if len(own)
        else np.zeros(0, np.int64)
    )
    return P[keep], own[keep], T[keep]


def _hulls(
    cTt: SE3,
    keys: list,
    push: dict,
    K: np.ndarray,
    blk: tuple,
    pushes: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Projected convex hulls ``(M, 8, 2)`` (padded) of the model's blocks and their depths.

    ``pushes (M,)``, when given, replaces ``push`` per row (one block at many pushes).
    """
    import cv2

    if pushes is not None:
        T = cTt.as_matrix() @ np.stack(
            [_block_mats([k], {k: float(d)}, blk)[0] for k, d in zip(keys, pushes, strict=True)]
        )
    else:
        T = _camera_T_blocks(cTt, keys, push, blk)
    c = box_corners(T, np.tile(np.array(blk) / 2, (len(T), 1)))
    z = np.maximum(c[..., 2], 1e-3)
    uv = np.stack([K[0, 0] * c[..., 0] / z + K[0, 2], K[1, 1] * c[..., 1] / z + K[1, 2]], -1)
    out = np.empty((len(T), 8, 2))
    for j in range(len(T)):
        h = uv[j][cv2.convexHull(uv[j].astype(np.float32), returnPoints=False)[:, 0]]
        out[j, : len(h)] = h
        out[j, len(h) :] = h[-1]
    return out, T[:, 2, 3]


def _poly_dist(p: np.ndarray, polys: np.ndarray) -> np.ndarray:
    """Distance of each point ``(N, 2)`` to the boundary of its polygon ``(N or 1, K, 2)``."""
    a = polys
    ab = np.roll(polys, -1, axis=1) - a
    L2 = np.maximum(np.sum(ab * ab, axis=2), 1e-12)
    ap = p[:, None, :] - a
    s = np.clip(np.sum(ap * ab, axis=2) / L2, 0.0, 1.0)
    d = ap - s[..., None] * ab
    return np.sqrt(np.min(np.sum(d * d, axis=2), axis=1))


def _extents(model: _Model, blk: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Tower-frame axis-aligned extents ``lo, hi (M, 3)`` of the model's blocks."""
    c = _block_mats(model.keys, model.push, blk)[:, :3, 3]
    half = (
        np.array(
            [
                (blk[0], blk[1], blk[2]) if lv % 2 == 0 else (blk[1], blk[0], blk[2])
                for lv, _ in model.keys
            ]
        )
        / 2
    )
    return c - half, c + half


def _edge_terms(
    edges: tuple, pairs: dict, model: _Model, blk: tuple, camera_in_tower: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The boundary points that are true outlines of their owner's block.

    A true outline lies next to background or next to a block it hides. Of two disjoint
    boxes the one on the camera's side of the plane that separates them hides the other
    (the tower's boxes are axis-aligned, so the plane is across the axis of largest gap).
    Returns the points and their model block (0-based).
    """
    P, own, T = edges
    n = max(int(own.max(initial=0)), int(T.max(initial=0))) + 1
    lut = np.full(n, -1, np.int64)
    lut[0] = -2  # background
    for i, j in pairs.items():
        lut[i] = j - 1
    jo, jt = lut[own], lut[T]
    use = jo >= 0
    both = np.flatnonzero(use & (jt >= 0))
    front = np.zeros(len(P), bool)
    if len(both):
        lo, hi = _extents(model, blk)
        a, b = jo[both], jt[both]
        gap_ab = lo[b] - hi[a]  # a below b along each axis
        gap_ba = lo[a] - hi[b]
        sep = np.maximum(gap_ab, gap_ba)
        ax = np.argmax(sep, axis=1)
        r = np.arange(len(both))
        below = gap_ab[r, ax] >= gap_ba[r, ax]
        plane = np.where(below, (hi[a, ax] + lo[b, ax]) / 2, (hi[b, ax] + lo[a, ax]) / 2)
        cam = camera_in_tower[ax]
        front[both] = np.where(below, cam < plane, cam > plane)
    use &= (jt == -2) | front
    return P[use], jo[use]


def _refine(
    cTt: SE3, model: _Model, pairs: dict, edges: tuple, K: np.ndarray, blk: tuple
) -> tuple[SE3, float]:
    """Robust least squares of the blocks' outlines on the matched masks' true outlines."""
    from scipy.optimize import least_squares

    P, J = _edge_terms(edges, pairs, model, blk, cTt.inverse().translation)
    if len(P) < 12:
        return cTt, float("nan")

    def res(x: np.ndarray) -> np.ndarray:
        T = SE3(SO3.exp(x[:3]), x[3:])
        polys, _ = _hulls(T, model.keys, model.push, K, blk)
        return _poly_dist(P, polys[J])

    x0 = np.r_[cTt.rotation.log(), cTt.translation]
    sol = least_squares(res, x0, loss="soft_l1", f_scale=1.5, x_scale="jac", max_nfev=60)
    return SE3(SO3.exp(sol.x[:3]), sol.x[3:]), float(np.median(np.abs(sol.fun)))


def fit_tower(
    labels: np.ndarray,
    camera: PinholeCamera,
    *,
    levels: int | None = None,
    size: tuple[float, float, float] = BLOCK,
    min_visible_px: int = 40,
    push_tolerance_m: float = 0.004,
    max_width: int | None = 800,
    prior: SE3 | None = None,
) -> TowerFit:
    """Fit a Jenga tower to an instance image of its blocks.

    Parameters
    ----------
    labels : (H, W) int array
        Instance image of ``camera`` (distorted, as captured): 0 background, one positive label
        per block mask (e.g. a segmenter's masks painted in order of score).
    camera : PinholeCamera
        The camera's intrinsics and distortion.
    levels : int, optional
        The tower's number of levels when known (else estimated from the silhouette).
    size : (float, float, float)
        Block (length, width, height), m.
    min_visible_px : int
        A slot the model predicts smaller than this (px) is ``unknown``.
    push_tolerance_m : float
        A push is reported only when every push fitting about as well lies within this of it.
    max_width : int, optional
        Wider images are fitted at this width (labels resized nearest, the camera scaled);
        ``visible_px`` are then at that resolution. None: full resolution.
    prior : SE3, optional
        ``camera_T_tower`` from the previous frame (tracking; needs ``levels``): the
        silhouette search is skipped and the frame is kept as given (no 180-degree flip).
    """
    lab = np.asarray(labels)
    if lab.ndim != 2 or not np.issubdtype(lab.dtype, np.integer):
        raise InvalidInputError(
            f"labels: expected an (H, W) integer instance image, got {lab.dtype} {lab.shape}"
        )
    if (lab.shape[1], lab.shape[0]) != tuple(camera.size):
        raise InvalidInputError(
            f"labels: {lab.shape[1]}x{lab.shape[0]} px, but the camera is "
            f"{camera.size[0]}x{camera.size[1]}"
        )
    if lab.min() < 0:
        raise InvalidInputError("labels: negative instance labels")
    scale = 1.0
    if max_width and camera.size[0] > max_width:  # fit at a working resolution
        import cv2

        scale = camera.size[0] / max_width
        camera = camera.scaled(max_width / camera.size[0])
        lab = cv2.resize(lab.astype(np.int32), camera.size, interpolation=cv2.INTER_NEAREST)
    ideal = undistort_labels(lab, camera)
    valid = undistort_labels(np.ones_like(lab, dtype=np.int32), camera) > 0
    ids, obs = np.unique(ideal, return_inverse=True)
    obs = obs.reshape(ideal.shape).astype(np.int64)
    if ids[0] != 0:
        obs += 1
        ids = np.r_[0, ids]
    n_obs = len(ids) - 1
    fg = obs > 0
    if fg.sum() >= 200:
        fg = _main_group(fg)
        obs = np.where(fg, obs, 0)
    if fg.sum() < 200 or n_obs == 0:
        raise InvalidInputError(f"labels: {int(fg.sum())} foreground pixels; no tower to fit")
    K = camera.K
    W, H = camera.size
    a = max(3 * size[1] + 2 * GAP, size[0]) / 2
    edges = _edges(obs, valid)

    def score_of(cTt: SE3, m: _Model) -> tuple[float, tuple]:
        r = _match(obs, n_obs, _render(cTt, m, K, (W, H), size), len(m.keys))
        return r[2] - (r[3] - r[2]), r

    # hypotheses: silhouette solutions x level parity x level count, scored by matching
    if prior is not None:  # tracking: start from the previous pose, frame kept
        if levels is None:
            raise InvalidInputError("fit_tower: a prior pose needs levels (the tower's count)")
        sil = [(float("nan"), prior, levels * size[2])]
        parities = (0,)
    else:
        sil = _fit_silhouette(fg, valid, K, a, None if levels is None else levels * size[2])
        parities = (0, 1)
    hyps = []
    for rms, T0, h in sil[:4]:
        n0 = max(1, round(h / size[2]))
        counts = [levels] if levels is not None else sorted({max(1, n0 + d) for d in (-1, 0, 1)})
        for parity in parities:
            T = T0 @ _rz(parity * np.pi / 2)
            for n in counts:
                m = _Model([(lv, s) for lv in range(n) for s in range(3)], {})
                sc, r = score_of(T, m)
                hyps.append((sc, T, n, m, r, rms))
    hyps.sort(key=lambda c: -c[0])

    def full(n: int) -> _Model:
        return _Model([(lv, s) for lv in range(n) for s in range(3)], {})

    def refined(T: SE3, n: int, r: tuple) -> tuple[float, SE3, tuple]:
        for _ in range(2):
            T, _ = _refine(T, full(n), r[0], edges, K, size)
            sc, r = score_of(T, full(n))
        return sc, T, r

    # the tower is periodic: a fit can slip by a level (with the other parity); try the
    # neighbouring discrete hypotheses of each refined one until none is better
    lift = {
        d: SE3(SO3.exp([0.0, 0.0, np.pi / 2]), np.array([0.0, 0.0, d * size[2]])) for d in (-1, 1)
    }
    best = None
    for sc, T, n, _, r, rms in hyps[:4]:
        sc, T, r = refined(T, n, r)
        while True:
            moves = [(T, n + 1), (T, n - 1), (T @ lift[-1], n + 1), (T @ lift[1], n - 1)]
            if levels is not None:
                moves = [mv for mv in moves if mv[1] == levels]
            cand = [(score_of(T2, full(n2)), T2, n2) for T2, n2 in moves if n2 >= 1]
            if not cand:
                break
            (sc2, r2), T2, n2 = max(cand, key=lambda c: c[0][0])
            if sc2 <= sc:
                break
            sc, T, r = refined(T2, n2, r2)
            n = n2
        if best is None or sc > best[0]:
            best = (sc, T, n, full(n), r, rms)
    _, cTt, n, model, r, sil_rms = best

    # missing or pushed: each block the model mispredicts is kept, pushed or removed, whichever
    # makes the model agree with clearly more pixels (a missing front block shows the block
    # behind it; a pushed one no longer overlaps its slot)
    model, _, r = _missing_or_pushed(obs, n_obs, cTt, model, r, K, (W, H), size, min_visible_px)
    cTt, _ = _refine(cTt, model, r[0], edges, K, size)
    _, r = score_of(cTt, model)

    # pushes, then the pose again with them
    pushes = _pushes(cTt, model, r, edges, K, size, min_visible_px, push_tolerance_m)
    for k, v in model.push.items():  # the outline could not pin it down: keep the pixel fit's
        if pushes.get(k) is None:
            pushes[k] = v
    model = _Model(model.keys, {k: v for k, v in pushes.items() if v is not None})
    cTt, outline = _refine(cTt, model, r[0], edges, K, size)
    if prior is None and cTt.inverse().translation[0] < 0:  # the camera on the +x side
        cTt = cTt @ _rz(np.pi)
        model = _Model(
            [_flip(k) for k in model.keys], {_flip(k): -v for k, v in model.push.items()}
        )
        pushes = {_flip(k): (None if v is None else -v) for k, v in pushes.items()}
    fit = _report(obs, ids, n_obs, cTt, n, model, pushes, K, (W, H), size, min_visible_px, sil_rms)
    base, top = _ends_visible(obs, valid, cTt, model, n, K, (W, H), size, min_visible_px)
    status = fit.status
    if not base and levels is None:  # the level count is a guess (the pipeline says so)
        status = Status.QUESTIONABLE
    return replace(
        fit, outline_px=outline * scale, base_visible=base, top_visible=top, status=status
    )


def _ends_visible(
    obs: np.ndarray, valid: np.ndarray, cTt: SE3, model: _Model, n: int, K, wh, size, min_px: int
) -> tuple[bool, bool]:
    """Whether the image shows that the tower ends where the fit says (base, top).

    A hypothetical extra level below the base (above the top) must show at least ``min_px``
    pixels, inside the image and in front of the fitted blocks, that are observed as
    background. A tower running out of the image there (or hidden) leaves the end unverified.
    """
    out = []
    for lv in (-1, n):
        ext = _Model([(lv, s) for s in range(3)] + model.keys, model.push, model.absent)
        pred = _render(cTt, ext, K, wh, size)
        seen = (pred >= 1) & (pred <= 3) & valid & (obs == 0)
        out.append(int(np.count_nonzero(seen)) >= min_px)
    return out[0], out[1]


def _missing_or_pushed(
    obs: np.ndarray,
    n_obs: int,
    cTt: SE3,
    model: _Model,
    r: tuple,
    K: np.ndarray,
    wh: tuple[int, int],
    blk: tuple,
    min_visible_px: int,
) -> tuple[_Model, float, tuple]:
    """Keep, push or remove each block the model mispredicts, whichever agrees best.

    A missing front block shows the block behind it; a pushed one no longer overlaps its slot.
    Removal must win by ``max(min_visible_px / 4, 15 %)`` of the block's predicted pixels, a
    push by 20 % and may not take another block's mask. Options differ only around the block,
    so each is rendered in that window and added to the confusion outside it.
    """
    W, H = wh
    grid = [float(d) for d in np.arange(-0.04, 0.0401, 0.0025) if abs(d) > 1e-9]
    lab = _render(cTt, model, K, wh, blk)
    C = _confusion(obs, lab, n_obs, len(model.keys))
    hidden = _hidden_push_candidates(obs, n_obs, r, cTt, model, K, blk, min_visible_px)
    cands = _candidates(r, model, min_visible_px, hidden)
    for k in cands + cands:
        if k in model.absent:
            continue
        jk = model.keys.index(k) + 1
        vis = float(r[4][jk])
        box = _push_corridor(cTt, k, K, blk)
        if box is None:
            continue
        x0, y0 = max(int(box[0]) - 2, 0), max(int(box[1]) - 2, 0)
        x1, y1 = min(int(box[2]) + 3, W), min(int(box[3]) + 3, H)
        if x1 <= x0 or y1 <= y0:
            continue
        win = (slice(y0, y1), slice(x0, x1))
        o_win = obs[win]
        C_out = C - _confusion(o_win, lab[win], n_obs, len(model.keys))

        # the window without block k, once; each option then only adds block k by depth
        removed = _Model(model.keys, model.push, model.absent | {k})
        Tw = _camera_T_blocks(cTt, model.keys, model.push, blk)
        half = np.tile(np.array(blk) / 2, (len(Tw), 1))
        half[[q in removed.absent for q in model.keys]] = 0.0
        l_static, d_static = box_window(Tw, half, K, (x0, y0, x1, y1))

        win_box = (x0, y0, x1, y1)

        def local(
            m: _Model,
            k: tuple[int, int] = k,
            jk: int = jk,
            static: tuple = (l_static, d_static, C_out, o_win, win_box),
        ) -> tuple[float, tuple, np.ndarray]:
            ls, ds, c_out, ow, wb = static
            if k in m.absent:
                lw = ls
            else:
                Tk = _camera_T_blocks(cTt, [k], m.push, blk)
                _, dk = box_window(Tk, (np.array(blk) / 2)[None], K, wb)
                lw = np.where(dk < ds, jk, ls).astype(np.int32)
            rr = _assign(c_out + _confusion(ow, lw, n_obs, len(m.keys)))
            return 2 * rr[2] - rr[3], rr, lw

        s0, _, _ = local(model)
        s_rm, r_rm, l_rm = local(removed)
        options = [
            (s0, r, model, None),
            (s_rm - max(0.25 * min_visible_px, 0.15 * vis), r_rm, removed, l_rm),
        ]
        others = set(r[0].values()) - {jk}
        free = set(range(1, n_obs + 1)) - set(r[0])
        for d in grid:
            pushed = _Model(model.keys, {**model.push, k: d}, model.absent)
            s_d, r_d, l_d = local(pushed)
            if not others <= set(r_d[0].values()):  # a push may not take another block's mask
                continue
            if k in hidden:  # out of hiding: it must explain an unexplained mask, and well
                got = [i for i, j in r_d[0].items() if j == jk]
                if not got or got[0] not in free or r_d[1][got[0]] < 0.5:
                    continue
            options.append((s_d - max(0.25 * min_visible_px, 0.2 * vis), r_d, pushed, l_d))
        _, r, model, lw = max(options, key=lambda o: o[0])
        if lw is not None:
            lab[win] = lw
            C = _confusion(obs, lab, n_obs, len(model.keys))
    model = model.compact()
    lab = _render(cTt, model, K, wh, blk)
    r = _match(obs, n_obs, lab, len(model.keys))
    return model, 2 * r[2] - r[3], r


def _push_corridor(
    cTt: SE3, k: tuple[int, int], K: np.ndarray, blk: tuple
) -> tuple[float, float, float, float] | None:
    """Image box ``(u0, v0, u1, v1)`` of block ``k`` over pushes of +-45 mm (None: behind)."""
    ends = [cTt @ slot_pose(k[0], k[1], d, blk) for d in (-0.045, 0.045)]
    c = box_corners(np.array([e.as_matrix() for e in ends]), np.tile(np.array(blk) / 2, (2, 1)))
    c = c.reshape(-1, 3)
    if np.any(c[:, 2] <= 0.01):
        return None
    u = K[0, 0] * c[:, 0] / c[:, 2] + K[0, 2]
    v = K[1, 1] * c[:, 1] / c[:, 2] + K[1, 2]
    return float(u.min()), float(v.min()), float(u.max()), float(v.max())


def _candidates(
    r: tuple, model: _Model, min_visible_px: int, hidden: set | frozenset = frozenset()
) -> list[tuple[int, int]]:
    """Blocks the model mispredicts, the most visible first.

    Mispredicted: unmatched or IoU <= 0.85; then the unmatched ones in ``hidden`` (predicted
    hidden, but a push would show them).
    """
    inv = _inv(r[0])
    c = [
        (-r[4][j + 1], k)
        for j, k in enumerate(model.keys)
        if r[4][j + 1] >= min_visible_px and r[1].get(inv.get(j + 1, -1), 0.0) <= 0.85
    ]
    out = [k for _, k in sorted(c)]
    return out + [k for k in model.keys if k in hidden and k not in out]


def _hidden_push_candidates(
    obs: np.ndarray, n_obs: int, r: tuple, cTt: SE3, model: _Model, K, blk, min_px: int
) -> set[tuple[int, int]]:
    """Hidden blocks that a push could show.

    Blocks predicted hidden (< ``min_px``) whose push corridor (+-45 mm along their length)
    overlaps an observed mask of >= ``min_px`` pixels that no block explains: a block pushed
    out from behind its neighbours shows only the part that sticks out.
    """
    matched = set(r[0])
    boxes = []
    for i in range(1, n_obs + 1):
        if i in matched:
            continue
        ys, xs = np.nonzero(obs == i)
        if len(xs) >= min_px:
            boxes.append((xs.min(), ys.min(), xs.max(), ys.max()))
    out: set[tuple[int, int]] = set()
    if not boxes:
        return out
    for j, k in enumerate(model.keys):
        if r[4][j + 1] >= min_px or k in model.absent:
            continue
        box = _push_corridor(cTt, k, K, blk)
        if box is not None and any(
            box[0] <= bx1 and bx0 <= box[2] and box[1] <= by1 and by0 <= box[3]
            for bx0, by0, bx1, by1 in boxes
        ):
            out.add(k)
    return out


def _flip(k: tuple[int, int]) -> tuple[int, int]:
    """A slot's name in the tower frame turned by 180 degrees."""
    return (k[0], 2 - k[1])


def _inv(pairs: dict[int, int]) -> dict[int, int]:
    return {j: i for i, j in pairs.items()}


def _report(
    obs, ids, n_obs, cTt, n, model, pushes, K, wh, size, min_visible_px, sil_rms
) -> TowerFit:
    pairs, ious, agree, union, am = _match(
        obs, n_obs, _render(cTt, model, K, wh, size), len(model.keys)
    )
    inv = _inv(pairs)
    slots = []
    for lv in range(n):
        for s in range(3):
            k = (lv, s)
            if k in model.keys:
                j = model.keys.index(k) + 1
                i = inv.get(j)
                vis = int(am[j])
                state = (
                    "present"
                    if i is not None
                    else ("unknown" if vis < min_visible_px else "missing")
                )
                push = pushes.get(k) if i is not None else None
                slots.append(
                    SlotState(
                        lv,
                        s,
                        state,
                        None if i is None else int(ids[i]),
                        0.0 if i is None else ious[i],
                        push,
                        slot_pose(lv, s, push or 0.0, size),
                        vis,
                    )
                )
            else:
                full = _Model([*model.keys, k], model.push)
                vis = int(np.count_nonzero(_render(cTt, full, K, wh, size) == len(full.keys)))
                state = "missing" if vis >= min_visible_px else "unknown"
                slots.append(
                    SlotState(lv, s, state, None, 0.0, None, slot_pose(lv, s, 0.0, size), vis)
                )
    status = Status.OK if agree >= 0.8 * union else Status.QUESTIONABLE
    return TowerFit(cTt, n, slots, status, sil_rms, agree / max(union, 1))


def _pushes(
    cTt: SE3,
    model: _Model,
    match: tuple,
    edges: tuple,
    K: np.ndarray,
    blk: tuple,
    min_visible_px: int,
    tol_m: float,
) -> dict[tuple[int, int], float | None]:
    """Per visible block, the push (m) whose outline fits its mask's true outline best.

    None when the pushes fitting within a pixel's worth of that span more than ``tol_m``.
    """
    pairs, _, _, _, am = match
    P, J = _edge_terms(edges, pairs, model, blk, cTt.inverse().translation)
    grid = np.arange(-0.04, 0.04 + 1e-9, 0.0005)
    out: dict[tuple[int, int], float | None] = {}
    for j, k in enumerate(model.keys):
        sel = np.equal(J, j)
        if am[j + 1] < min_visible_px or sel.sum() < 8:
            continue
        p = P[sel]
        polys, _ = _hulls(cTt, [k] * len(grid), {}, K, blk, grid)
        e = _poly_dist(np.tile(p, (len(grid), 1)), np.repeat(polys, len(p), axis=0))
        cost = np.sum(2 * (np.sqrt(1 + (e.reshape(len(grid), -1) / 1.5) ** 2) - 1), axis=1)
        good = grid[cost <= cost.min() + 1.0 * np.sqrt(len(p))]
        out[k] = float(np.mean(grid[cost == cost.min()])) if np.ptp(good) <= tol_m else None
    return out
