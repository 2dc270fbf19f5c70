"""The tower's pose from the detected corners of its blocks' faces: IPPE on a tower side.

One block face of a distant tower is 15-40 px tall, where half a pixel of corner error is ~2
degrees (:func:`robopercept.pose.planar.rectangle_pose`). The faces of one side of the tower
(the end faces of one level's blocks, the long side faces of the next) are coplanar up to the
blocks' placement, so :func:`tower_pose_from_faces` solves IPPE on all of that side's corners
at once (the largest such group), then refines the pose by Levenberg-Marquardt on the corners of
every face given (other sides too: a 3-D object fixes the rotation better than a plane), each
face's corners re-associated by the joint pose and gated. A block's pose is then
``camera_T_tower @ slot_pose(level, slot)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry import SE3, SO3
from robopercept.pose.planar import (
    PnPResult,
    _angle,
    _finish,
    _ippe,
    rectangle_corners,
    rectangle_pose,
)
from robopercept.pose.tower import BLOCK, slot_pose

__all__ = ["FACES", "BlockFace", "block_T_face", "tower_pose_from_faces"]

#: block faces by their outward normal in the block frame (x along the length, z up)
FACES = ("+x", "-x", "+y", "-y")


@dataclass(frozen=True)
class BlockFace:
    """A detected vertical face of block ``(level, slot)`` (0-based, as :func:`slot_pose`).

    ``face``: one of :data:`FACES` (``+x``/``-x``: the end faces, ``+y``/``-y``: the long
    sides); ``corners_uv (4, 2)``: its image corners (distorted pixels) in any cyclic order.
    """

    level: int
    slot: int
    face: str
    corners_uv: np.ndarray


def block_T_face(face: str, size: tuple[float, float, float] = BLOCK) -> tuple[SE3, tuple]:
    """``block_T_face`` of a vertical face and its (width, height), m.

    The face frame is :func:`~robopercept.pose.planar.rectangle_corners`': centred, z into the
    block, x horizontal, y down the face.
    """
    L, W, H = size
    table = {
        "+x": ((1, 0, 0), (L / 2, 0, 0), (0, -1, 0), (W, H)),
        "-x": ((-1, 0, 0), (-L / 2, 0, 0), (0, 1, 0), (W, H)),
        "+y": ((0, 1, 0), (0, W / 2, 0), (1, 0, 0), (L, H)),
        "-y": ((0, -1, 0), (0, -W / 2, 0), (-1, 0, 0), (L, H)),
    }
    if face not in table:
        raise InvalidInputError(f"face: expected one of {', '.join(FACES)}, got {face!r}")
    n, centre, x_axis, wh = table[face]
    z, x = -np.array(n, float), np.array(x_axis, float)
    M = np.eye(4)
    M[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    M[:3, 3] = centre
    return SE3.from_matrix(M), wh


def _check(faces: Sequence[BlockFace]) -> list[np.ndarray]:
    if len(faces) == 0:
        raise InvalidInputError("faces: expected at least one detected block face, got none")
    out = []
    for k, f in enumerate(faces):
        uv = np.asarray(f.corners_uv, np.float64)
        if uv.shape != (4, 2) or not np.all(np.isfinite(uv)):
            raise InvalidInputError(
                f"faces[{k}]: expected 4 finite corners (4, 2), got {uv.shape}"
                + ("" if uv.shape != (4, 2) else " with NaN/Inf")
            )
        if f.face not in FACES or int(f.level) < 0 or int(f.slot) not in (0, 1, 2):
            raise InvalidInputError(
                f"faces[{k}]: level {f.level}, slot {f.slot}, face {f.face!r}: expected level "
                f">= 0, slot 0-2 and a face of {', '.join(FACES)}"
            )
        out.append(uv)
    return out


def tower_pose_from_faces(
    faces: Sequence[BlockFace],
    camera: PinholeCamera,
    *,
    prior: SO3 | None = None,
    size: tuple[float, float, float] = BLOCK,
    gate_px: float = 3.0,
    sigma_px: float = 0.5,
) -> PnPResult:
    """``camera_T_tower`` from the detected corners of block faces.

    Parameters
    ----------
    faces : sequence of BlockFace
        Detected faces with their blocks' level and slot (e.g. from
        :func:`~robopercept.pose.tower.fit_tower`'s assignment) and corners (e.g.
        :func:`~robopercept.vision.polygon.quad_from_mask` on each face's mask).
    camera : PinholeCamera
        Intrinsics and distortion.
    prior : SO3, optional
        An expected ``camera_R_tower`` (an eye-in-hand camera knows its orientation roughly):
        resolves each face's corner order and IPPE's two solutions. Without it the faces' own
        best fits decide, and the result is ``questionable`` when they were ambiguous.
    size : (float, float, float)
        Block (length, width, height), m.
    gate_px : float
        After the first joint fit a detected corner farther than this from its face's
        predicted corners is dropped, px.
    sigma_px : float
        Corner noise for the covariance, px.
    """
    uvs = _check(faces)
    # each face: its corners in the tower frame, its outward normal, its corner order
    obj_t, normals, ordered, ambiguous = [], [], [], False
    for f, uv in zip(faces, uvs, strict=True):
        bTf, wh = block_T_face(f.face, size)
        tTf = slot_pose(int(f.level), int(f.slot), 0.0, size) @ bTf
        fprior = None if prior is None else prior @ tTf.rotation
        r = rectangle_pose(uv, wh, camera, prior=fprior, sigma_px=sigma_px)
        obj = rectangle_corners(wh)
        if r.status in (Status.DEGENERATE, Status.FAILED):
            proj = None
        else:
            ambiguous |= r.status is Status.QUESTIONABLE
            proj, _ = camera.project(r.camera_T_object.act(obj))
        order = (
            list(range(4))
            if proj is None
            else [int(np.argmin(np.linalg.norm(uv - p, axis=1))) for p in proj]
        )
        obj_t.append(tTf.act(obj))
        normals.append(-tTf.rotation.matrix[:, 2])
        ordered.append(uv[order] if proj is not None and len(set(order)) == 4 else None)
    # the largest group of coplanar faces (one side of the tower), by outward normal
    keys = [tuple(np.round(n[:2]).astype(int)) for n in normals]
    usable = [k for k, o in zip(keys, ordered, strict=True) if o is not None]
    if not usable:
        return PnPResult(SE3(), np.full((6, 6), np.nan), float("nan"), Status.DEGENERATE)
    side = max(set(usable), key=usable.count)
    group = [i for i, k in enumerate(keys) if k == side and ordered[i] is not None]
    P = np.concatenate([obj_t[i] for i in group])
    U = np.concatenate([ordered[i] for i in group])
    # the side's plane frame: z into the tower, through the corners' mean
    z = -np.array([side[0], side[1], 0.0], float)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    c = P.mean(0)
    tTp = SE3(SO3.from_matrix(np.column_stack([x, np.cross(z, x), z])), c)
    Pp = tTp.inverse().act(P)
    Pp[:, 2] = 0.0  # faces of one side differ by the gap between blocks (< 1 mm)
    sols = _ippe(Pp, U, camera)
    if not sols:
        return PnPResult(SE3(), np.full((6, 6), np.nan), float("nan"), Status.FAILED)
    if prior is not None:
        pprior = prior @ tTp.rotation
        sols.sort(key=lambda s: _angle(pprior, s[0].rotation))
    cTt = sols[0][0] @ tTp.inverse()
    other = None
    if len(sols) > 1:
        other = (sols[1][0] @ tTp.inverse(), sols[1][1])
        ambiguous |= prior is None and sols[1][1] < 1.5 * sols[0][1] + 0.1
    # every face's corners, re-associated by the joint pose (nearest within gate_px)
    A, B = P, U
    for _ in range(3):
        r = _finish(cTt, A, B, camera, sigma_px, other, ambiguous, True)
        cTt = r.camera_T_object
        pa, pb = [], []
        for obj, uv in zip(obj_t, uvs, strict=True):
            pr, ok = camera.project(cTt.act(obj))
            for p, o, v in zip(pr, obj, ok, strict=True):
                d = np.linalg.norm(uv - p, axis=1)
                j = int(np.argmin(d))
                if v and d[j] <= gate_px:
                    pa.append(o)
                    pb.append(uv[j])
        if len(pa) < 6:
            break
        A, B = np.array(pa), np.array(pb)
    return _finish(cTt, A, B, camera, sigma_px, other, ambiguous, True)
