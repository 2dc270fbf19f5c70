"""Planar pose (IPPE): exact on exact corners, covariance consistent with the image noise, the
flip and aspect ambiguities of small faces reported or resolved by a prior, and the Jenga
faces of rendered towers from their detected corners."""

from __future__ import annotations

import numpy as np
import pytest
from tests.vision.test_polygon import convex_mask

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry import SE3, SO3
from robopercept.pose import planar_pose, rectangle_corners, rectangle_pose
from robopercept.pose.tower_faces import FACES, block_T_face
from robopercept.sim.datasets.jenga import BLOCK, render_jenga
from robopercept.vision.polygon import quad_from_mask

CAM = PinholeCamera([[560, 0, 319.5], [0, 560, 239.5], [0, 0, 1]], [-0.08, 0, 0, 0, 0], (640, 480))


def _rot_err(a: SO3, b: SO3) -> float:
    return float(np.degrees(np.linalg.norm((a.inverse() @ b).log())))


def test_exact_corners_give_the_exact_pose() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        T = SE3(SO3.exp(rng.normal(0, 0.4, 3)), [rng.normal(0, 0.05), rng.normal(0, 0.05), 0.5])
        uv, _ = CAM.project(T.act(rectangle_corners((0.2, 0.1))))
        r = rectangle_pose(uv[[2, 3, 0, 1]], (0.2, 0.1), CAM, prior=T.rotation)
        assert r.status is Status.OK and r.rms_px < 1e-6
        assert _rot_err(r.camera_T_object.rotation, T.rotation) < 1e-6
        assert np.linalg.norm(r.camera_T_object.translation - T.translation) < 1e-9


def test_covariance_matches_the_scatter() -> None:
    """0.3 px corner noise on a 0.2 x 0.1 m target at 0.5 m, 300 trials: the mean NEES of the
    6-DoF error under the reported covariance is 6 (its dimension) within sampling error."""
    rng = np.random.default_rng(2)
    T = SE3(SO3.exp([0.3, -0.2, 0.1]), [0.02, -0.01, 0.5])
    obj = rectangle_corners((0.2, 0.1))
    obj = np.concatenate([obj, 0.5 * obj])  # an inner rectangle too: 8 points
    uv0, _ = CAM.project(T.act(obj))
    nees = []
    for _ in range(300):
        r = planar_pose(
            obj, uv0 + rng.normal(0, 0.3, uv0.shape), CAM, prior=T.rotation, sigma_px=0.3
        )
        xi = (T.inverse() @ r.camera_T_object).log()
        nees.append(xi @ np.linalg.solve(r.cov, xi))
    assert 5.0 <= np.mean(nees) <= 7.0, np.mean(nees)


def test_small_oblique_face_is_ambiguous_without_a_prior() -> None:
    """A Jenga end face (25 x 15 mm) at 0.6 m, turned 40 deg, with 0.5 px corner noise:
    without a prior most poses are reported questionable; with a prior 10 deg off none is
    flipped (all within 20 deg, 90 % within 8 deg: the noise on a 25 px face)."""
    rng = np.random.default_rng(3)
    size = (BLOCK[1], BLOCK[2])
    T = SE3(SO3.exp([0.0, np.deg2rad(40), 0.0]), [0.03, 0.02, 0.6])
    uv0, _ = CAM.project(T.act(rectangle_corners(size)))
    q, errs = 0, []
    for _ in range(100):
        uv = uv0 + rng.normal(0, 0.5, uv0.shape)
        q += rectangle_pose(uv, size, CAM).status is Status.QUESTIONABLE
        prior = T.rotation @ SO3.exp(np.deg2rad(10) * np.array([0.6, -0.8, 0.0]))
        r = rectangle_pose(uv, size, CAM, prior=prior)
        twin = min(
            _rot_err(r.camera_T_object.rotation, T.rotation @ S)
            for S in (SO3.exp([0, 0, 0]), SO3.exp([0, 0, np.pi]))
        )
        errs.append(twin)
    errs = np.array(errs)
    assert q >= 50 and errs.max() < 20.0 and np.mean(errs < 8.0) >= 0.85, (q, errs.max())


def test_bad_input() -> None:
    with pytest.raises(InvalidInputError, match=r"\(4, 2\)"):
        rectangle_pose(np.zeros((3, 2)), (0.1, 0.1), CAM)
    with pytest.raises(InvalidInputError, match="z = 0"):
        planar_pose(np.ones((4, 3)), np.zeros((4, 2)), CAM)
    with pytest.raises(InvalidInputError, match="NaN"):
        planar_pose(rectangle_corners((1, 1)), np.full((4, 2), np.nan), CAM)
    line = np.c_[np.linspace(100, 200, 4), np.full(4, 50.0)]
    assert rectangle_pose(line, (0.1, 0.05), CAM).status is Status.DEGENERATE


# ---- Jenga faces on rendered towers ---------------------------------------------------------

# block_T_face of the four vertical faces: z into the block, x horizontal, y down the face
_FACES = [block_T_face(name) for name in FACES]
_SYM = [SO3.exp(v) for v in ([0, 0, 0], [np.pi, 0, 0], [0, np.pi, 0], [0, 0, np.pi])]


def _front_faces(sample):
    """Per block with a fully visible vertical face facing the camera within 60 deg: that face's
    mask (the block's rendered mask within the face's projected outline), pose and size."""
    cTw = sample.world_T_camera.inverse()
    for k, b in enumerate(sample.blocks):
        inst = sample.instance == k + 1
        if inst.sum() < 300:
            continue
        cTb = cTw @ b.world_T_block
        best = None
        for bTf, size in _FACES:
            cTf = cTb @ bTf
            facing = cTf.rotation.matrix[:, 2] @ (cTf.translation / np.linalg.norm(cTf.translation))
            if facing < np.cos(np.deg2rad(60)):
                continue
            uv, ok = sample.camera.project(cTf.act(rectangle_corners(size)))
            if not ok.all():
                continue
            fm = inst & convex_mask(uv, inst.shape)
            d1, d2 = uv[2] - uv[0], uv[3] - uv[1]
            area = 0.5 * abs(d1[0] * d2[1] - d1[1] * d2[0])
            if area >= 300 and fm.sum() >= 0.97 * area and (best is None or facing > best[0]):
                best = (facing, fm, cTf, bTf, size)
        if best is not None:
            yield (*best[1:], cTb)


def test_jenga_face_pose_from_detected_corners() -> None:
    """Rendered towers (3 dataset seeds x 6 images, lens distortion, noise, blur): each block's
    front face is cut from its rendered mask by the face's projected outline (a stand-in for
    the face classification still to come), its corners found by :func:`quad_from_mask`, its
    pose by IPPE with a prior 10 deg off the truth (an eye-in-hand camera knows its
    orientation roughly). Measured (median over 217 faces): 2.5 deg and 5.5 mm for the block;
    the faces are 15-40 px tall, where half a pixel of corner error is ~2 deg. The issue's
    <= 1 deg / 2 mm needs more than one face: the tower side's, tests/pose/test_tower_faces.py."""
    rot, tr = [], []
    for seed in (0, 1, 2):
        for i in range(6):
            s = render_jenga(seed, i)
            for fm, cTf, bTf, size, cTb in _front_faces(s):
                corners, _ = quad_from_mask(fm, camera=s.camera)
                prior = cTf.rotation @ SO3.exp(np.deg2rad(10) * np.array([0.6, -0.8, 0.0]))
                r = rectangle_pose(corners, size, s.camera, prior=prior)
                est = r.camera_T_object @ bTf.inverse()
                rot.append(min(_rot_err(cTb.rotation @ S, est.rotation) for S in _SYM))
                tr.append(1000 * np.linalg.norm(est.translation - cTb.translation))
    rot, tr = np.array(rot), np.array(tr)
    print(f"{len(rot)} faces: {np.median(rot):.2f} deg, {np.median(tr):.2f} mm median")
    assert len(rot) >= 150
    assert np.median(rot) <= 3.0 and np.median(tr) <= 8.0
    assert np.percentile(rot, 90) <= 10.0  # no flips left
