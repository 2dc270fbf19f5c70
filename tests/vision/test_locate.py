"""3-D localization from a mask: depth back-projection, floor rays, front-face centre — on a
rendered box with exact truth, and synthetic point sets."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.camera.pinhole import PinholeCamera
from robopercept.errors import InvalidInputError
from robopercept.geometry import SE3, SO3
from robopercept.sim.products import aisle_camera_pose
from robopercept.sim.render import Material, Scene, render
from robopercept.vision.locate import floor_contact_points, front_face_centre, mask_points

CAM = PinholeCamera(
    [[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]], (-0.1, 0.02, 0, 0, 0), (320, 240)
)


def _box_view(x, y, yaw, pitch):
    """A 0.8 x 0.3 x 0.5 m box centred at (3, 0) on a floor (front face at y = 0.15)."""
    sc = Scene()
    sc.add_cuboid(
        SE3(SO3.identity(), [3.0, 0.0, 0.25]),
        (0.8, 0.3, 0.5),
        sc.material(Material((200, 30, 30))),
        sc.instance("box"),
    )
    f = np.array([[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]], float)
    sc.add_quad(f, f[:, :2], sc.material(Material((120, 120, 120))), sc.instance("floor"))
    T = aisle_camera_pose(x, y, yaw, 1.0, pitch)
    r = render(sc, CAM, T)
    return r, r.instance == 1, T


@pytest.mark.parametrize(
    ("x", "y", "yaw", "pitch"),
    [(3.0, 1.2, -np.pi / 2, 0.6), (1.5, 1.0, -0.6, 0.4), (4.6, 0.9, -2.3, 0.45)],
)
def test_front_face_centre_of_a_rendered_box(x, y, yaw, pitch):
    r, m, T = _box_view(x, y, yaw, pitch)
    assert m.sum() > 500 and not m[0].any() and not m[-1].any()
    truth = np.array([3.0, 0.15])
    pts = mask_points(m, r.depth, CAM, T)
    assert abs(np.median(pts[:, 2]) - 0.3) < 0.2 and pts[:, 2].max() < 0.52
    est, n = front_face_centre(pts, [0.0, 1.0])
    assert np.linalg.norm(est - truth) < 0.02 and n > 100
    fl = floor_contact_points(m, CAM, T)
    np.testing.assert_allclose(fl[:, 2], 0.0, atol=1e-9)
    est_f, _ = front_face_centre(fl, [0.0, 1.0])
    assert np.linalg.norm(est_f - truth) < 0.03


def test_front_face_centre_on_synthetic_points():
    rng = np.random.default_rng(0)
    face = np.c_[rng.uniform(-0.4, 0.4, 500), np.full(500, 0.15)]  # front face of a 0.8 m box
    side = np.c_[np.full(200, 0.4), rng.uniform(-0.15, 0.15, 200)]
    back = np.c_[np.full(50, 0.9), np.full(50, -0.5)]  # a stray ray far behind
    est, n = front_face_centre(np.r_[face, side, back] + [2.0, 1.0], [0.0, 1.0])
    # the side's last 5 cm are face points too: they pull the 98th percentile ~1 cm sideways
    np.testing.assert_allclose(est, [2.0, 1.15], atol=0.02)
    assert 500 <= n < 550  # face points plus the side's last 5 cm
    est, _ = front_face_centre(np.c_[face[:, 1], face[:, 0]], [-1.0, 0.0], percentile=0.0)
    np.testing.assert_allclose(est, [0.15, 0.0], atol=0.01)
    assert np.isnan(front_face_centre(np.zeros((0, 2)), [1, 0])[0]).all()
    with pytest.raises(InvalidInputError, match="normal"):
        front_face_centre(face, [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="points"):
        front_face_centre(np.zeros((3, 4)), [1, 0])


def test_masks_checked_against_the_camera_and_cut_off_columns_dropped():
    T = aisle_camera_pose(0, 0, 0, 1.0, 0.5)
    with pytest.raises(InvalidInputError, match="240, 320"):
        mask_points(np.zeros((10, 10), bool), np.ones((10, 10)), CAM, T)
    with pytest.raises(InvalidInputError, match="bool"):
        floor_contact_points(np.zeros((240, 320), np.uint8), CAM, T)
    with pytest.raises(InvalidInputError, match="depth"):
        mask_points(np.zeros((240, 320), bool), np.ones((10, 10)), CAM, T)
    m = np.zeros((240, 320), bool)
    m[200:, 100:120] = True  # touches the bottom row: the object's foot is not visible
    assert len(floor_contact_points(m, CAM, T)) == 0
    assert mask_points(np.zeros((240, 320), bool), np.ones((240, 320)), CAM, T).shape == (0, 3)
