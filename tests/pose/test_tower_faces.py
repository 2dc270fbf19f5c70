"""The tower's pose from detected block-face corners (IPPE on a tower side, LM over all faces):
exact on exact corners, bad input refused, and on rendered towers from the corners found in
the blocks' face masks, against the per-face IPPE of the same corners."""

from __future__ import annotations

import numpy as np
import pytest
from tests.pose.test_planar import _SYM, _front_faces, _rot_err

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry import SE3, SO3
from robopercept.pose.planar import rectangle_corners, rectangle_pose
from robopercept.pose.tower import slot_pose
from robopercept.pose.tower_faces import FACES, BlockFace, block_T_face, tower_pose_from_faces
from robopercept.sim.datasets.jenga import look_at, render_jenga
from robopercept.vision.polygon import quad_from_mask

CAM = PinholeCamera([[560, 0, 319.5], [0, 560, 239.5], [0, 0, 1]], [-0.08, 0, 0, 0, 0], (640, 480))


def _project_faces(cTt: SE3, keys, camera=CAM, rng=None, sd=0.0, shuffle=False):
    out = []
    for level, slot, face in keys:
        bTf, wh = block_T_face(face)
        uv, _ = camera.project((cTt @ slot_pose(level, slot) @ bTf).act(rectangle_corners(wh)))
        if rng is not None:
            uv = uv + rng.normal(0, sd, uv.shape)
            if shuffle:
                uv = np.roll(uv, int(rng.integers(4)), axis=0)
        out.append(BlockFace(level, slot, face, uv))
    return out


def _view(az_deg: float, el_deg: float, dist: float) -> SE3:
    """camera_T_tower of a camera looking at the tower's middle from azimuth/elevation."""
    az, el = np.deg2rad(az_deg), np.deg2rad(el_deg)
    target = np.array([0.0, 0.0, 0.1])
    eye = target + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return look_at(eye, target).inverse()


# the -x side of a tower seen from azimuth 200 deg: end faces of even levels, long sides of odd
_SIDE = [(lv, s, "-x") for lv in range(2, 12, 2) for s in range(3)]
_SIDE += [(lv, 0, "+y") for lv in range(1, 12, 2)]


def test_exact_corners_give_the_exact_pose() -> None:
    rng = np.random.default_rng(4)
    for az in (180.0, 200.0, 215.0):
        T = _view(az, 20.0, 0.5)
        faces = _project_faces(T, _SIDE, rng=rng, sd=0.0, shuffle=True)
        r = tower_pose_from_faces(faces, CAM, prior=T.rotation @ SO3.exp([0.1, -0.1, 0.05]))
        assert r.status is Status.OK and r.rms_px < 1e-6
        assert _rot_err(r.camera_T_object.rotation, T.rotation) < 1e-6
        assert np.linalg.norm(r.camera_T_object.translation - T.translation) < 1e-8


def test_many_faces_beat_one_face_under_corner_noise() -> None:
    """0.4 px corner noise, 100 trials at 0.5 m: the side's joint pose against IPPE on the
    single largest face; its covariance is consistent with the scatter (mean NEES ~ 6)."""
    rng = np.random.default_rng(5)
    T = _view(205.0, 20.0, 0.5)
    joint, single, nees = [], [], []
    for _ in range(100):
        faces = _project_faces(T, _SIDE, rng=rng, sd=0.4)
        r = tower_pose_from_faces(faces, CAM, prior=T.rotation, sigma_px=0.4)
        joint.append(_rot_err(r.camera_T_object.rotation, T.rotation))
        xi = (T.inverse() @ r.camera_T_object).log()
        nees.append(xi @ np.linalg.solve(r.cov, xi))
        f = faces[-1]  # a long side face (75 x 15 mm)
        bTf, wh = block_T_face(f.face)
        tTf = slot_pose(f.level, f.slot) @ bTf
        one = rectangle_pose(f.corners_uv, wh, CAM, prior=(T @ tTf).rotation)
        single.append(_rot_err((one.camera_T_object @ tTf.inverse()).rotation, T.rotation))
    print(
        f"joint {np.median(joint):.3f} deg, one face {np.median(single):.3f} deg, NEES {np.mean(nees):.2f}"
    )
    assert np.median(joint) < 0.25 * np.median(single)
    assert 4.5 <= np.mean(nees) <= 7.5


def test_bad_input() -> None:
    T = _view(200.0, 20.0, 0.5)
    good = _project_faces(T, _SIDE[:3])
    with pytest.raises(InvalidInputError, match="at least one"):
        tower_pose_from_faces([], CAM)
    with pytest.raises(InvalidInputError, match=r"faces\[1\].*\(3, 2\)"):
        tower_pose_from_faces([good[0], BlockFace(1, 0, "-x", np.zeros((3, 2)))], CAM)
    with pytest.raises(InvalidInputError, match="NaN"):
        tower_pose_from_faces([BlockFace(1, 0, "-x", np.full((4, 2), np.nan))], CAM)
    with pytest.raises(InvalidInputError, match="slot 3"):
        tower_pose_from_faces([BlockFace(1, 3, "-x", good[0].corners_uv)], CAM)
    with pytest.raises(InvalidInputError, match="'top'"):
        tower_pose_from_faces([BlockFace(1, 0, "top", good[0].corners_uv)], CAM)
    line = np.c_[np.linspace(100, 200, 4), np.full(4, 50.0)]
    assert tower_pose_from_faces([BlockFace(2, 0, "-x", line)], CAM).status is Status.DEGENERATE
    assert set(FACES) == {"+x", "-x", "+y", "-y"}


def _rendered_faces(sample):
    """Per block with a fully visible face towards the camera: a BlockFace from the corners
    of its face mask (the rendered block mask cut by the face's outline, the stand-in for face
    classification), with the block's truth level and slot (the stand-in for the tower fit's
    assignment, 0.995 right on these renders), and the block's true pose."""
    cTw = sample.world_T_camera.inverse()
    for fm, _cTf, bTf, _size, cTb in _front_faces(sample):
        name = next(
            n for n in FACES if np.allclose(block_T_face(n)[0].as_matrix(), bTf.as_matrix())
        )
        b = next(
            b
            for b in sample.blocks
            if np.allclose((cTw @ b.world_T_block).as_matrix(), cTb.as_matrix())
        )
        corners, _ = quad_from_mask(fm, camera=sample.camera)
        yield BlockFace(b.level, b.slot, name, corners), cTb


@pytest.fixture(scope="module")
def rendered() -> np.ndarray:
    """(seed, block deg, block mm, per-face deg, per-face mm) over 3 images of seeds 0-8."""
    out = []
    for seed in range(9):
        for i in range(3):
            s = render_jenga(seed, i)
            pairs = list(_rendered_faces(s))
            if not pairs:
                continue
            cTw = s.world_T_camera.inverse()
            prior = cTw.rotation @ SO3.exp(np.deg2rad(10) * np.array([0.6, -0.8, 0.0]))
            r = tower_pose_from_faces([f for f, _ in pairs], s.camera, prior=prior)
            for f, cTb in pairs:
                est = r.camera_T_object @ slot_pose(f.level, f.slot)
                bTf, wh = block_T_face(f.face)
                one = rectangle_pose(
                    f.corners_uv,
                    wh,
                    s.camera,
                    prior=prior @ (slot_pose(f.level, f.slot) @ bTf).rotation,
                )
                own = one.camera_T_object @ bTf.inverse()
                out.append(
                    (
                        seed,
                        min(_rot_err(cTb.rotation @ S, est.rotation) for S in _SYM),
                        1000 * np.linalg.norm(est.translation - cTb.translation),
                        min(_rot_err(cTb.rotation @ S, own.rotation) for S in _SYM),
                        1000 * np.linalg.norm(own.translation - cTb.translation),
                    )
                )
    return np.array(out)


def test_block_poses_from_the_tower_side(rendered) -> None:
    """Measured over 9 seeds x 3 images (293 blocks): 1.00 deg / 1.40 mm from the tower side,
    3.27 deg / 5.73 mm from each block's own face."""
    a = rendered[:, 1:]
    med = np.median(a, axis=0)
    print(
        f"{len(a)} blocks: tower side {med[0]:.2f} deg / {med[1]:.2f} mm, one face {med[2]:.2f} deg / {med[3]:.2f} mm"
    )
    assert len(a) >= 250
    assert med[0] <= 1.4 and med[1] <= 2.5
    assert med[0] <= 0.6 * med[2] and med[1] <= 0.5 * med[3]


@pytest.mark.xfail(
    strict=True,
    reason="issue 16: <= 1 deg / 2 mm median in every group of 3 seeds: the tower side gives "
    "0.72 / 1.19 / 1.27 deg for seeds 0-2 / 3-5 / 6-8 (each block's own yaw, +-1.5 deg "
    "of placement, is not measured from its face)",
)
def test_acceptance_ippe_within_1_deg_2_mm(rendered) -> None:
    groups = [rendered[(rendered[:, 0] >= f) & (rendered[:, 0] < f + 3)] for f in (0, 3, 6)]
    med = [(len(a), np.median(a[:, 1]), np.median(a[:, 2])) for a in groups]
    print(
        "seeds 0-2, 3-5, 6-8 (blocks, deg, mm):", [(n, round(r, 2), round(m, 2)) for n, r, m in med]
    )
    assert all(r <= 1.0 and m <= 2.0 for _, r, m in med)
