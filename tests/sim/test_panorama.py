import itertools

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.sim.panorama import MirrorModel, PanoramicCamera
from robopercept.sim.sensors import LaserScanner
from robopercept.sim.world import Surface, Wall, World

SQUARE = np.array([[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]], float)
L_ROOM = np.array([[0, 0], [6, 0], [6, 3], [3, 3], [3, 6], [0, 6], [0, 0]], float)


def _world(points):
    return World(
        "room",
        walls=[Wall(points, 2.5, Surface(np.array([200.0, 200.0, 200.0]), "brick", 0.3))],
        ceiling_height=2.5,
    )


def _oracle(points, o, ang):
    """Per-ray, per-edge line intersection written independently of the simulator."""
    out = np.full(len(ang), np.inf)
    for k, a in enumerate(ang):
        d = np.array([np.cos(a), np.sin(a)])
        for p, q in itertools.pairwise(points):
            e = q - p
            m = np.array([d, -e]).T
            if abs(np.linalg.det(m)) < 1e-15:
                continue
            t, u = np.linalg.solve(m, p - o)
            if t > 0 and 0 <= u <= 1:
                out[k] = min(out[k], t)
    return out


@pytest.mark.parametrize(
    ("points", "pose"),
    [(SQUARE, (1.0, 1.5, 0.3)), (L_ROOM, (1.0, 1.0, -0.7)), (L_ROOM, (4.5, 1.5, 2.0))],
)
def test_panorama_and_laser_ranges_exact(points, pose):
    world = _world(points)
    cam = PanoramicCamera(width=360, height=80, noise_std=0.0)
    view = cam.render(world, np.array(pose))
    ang = pose[2] + cam.bearings
    expect = _oracle(points, np.array(pose[:2]), ang)
    np.testing.assert_allclose(view.true_range.range, expect, rtol=0, atol=1e-9)
    scan, true = LaserScanner(beams=360, max_range=50.0).scan(np.array(pose), world)
    np.testing.assert_allclose(
        true,
        _oracle(points, np.array(pose[:2]), pose[2] + LaserScanner(beams=360).bearings),
        atol=1e-9,
    )
    assert np.array_equal(scan.range, true)


def test_square_room_closed_form():
    world = _world(SQUARE)
    cam = PanoramicCamera(width=720, height=60, noise_std=0.0)
    o = np.array([1.0, 1.5])
    view = cam.render(world, np.array([*o, 0.0]))
    c, s = np.cos(cam.bearings), np.sin(cam.bearings)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (4 - o[0]) / c, np.where(c < 0, -o[0] / c, np.inf))
        ty = np.where(s > 0, (4 - o[1]) / s, np.where(s < 0, -o[1] / s, np.inf))
    np.testing.assert_allclose(view.true_range.range, np.minimum(tx, ty), atol=1e-9)


def test_wall_floor_boundary_row_matches_pinhole_formula():
    world = _world(SQUARE)
    cam = PanoramicCamera(
        width=180, height=160, vfov=np.deg2rad(90), mount_height=1.0, noise_std=0.0
    )
    view = cam.render(world, np.array([1.3, 2.2, 0.4]))
    d = view.true_range.range
    expect_row = cam.cy + cam.focal * cam.mount_height / d
    errs = []
    for col in range(cam.width):
        wall_rows = np.flatnonzero(np.abs(view.depth[:, col] - d[col]) < 1e-9)
        if expect_row[col] >= cam.height - 1:
            continue
        errs.append(abs(wall_rows.max() + 0.5 - expect_row[col]))
    assert len(errs) > 100 and max(errs) <= 0.5


def test_panorama_image_and_donut():
    world = _world(SQUARE)
    cam = PanoramicCamera(width=360, height=160)
    view = cam.render(world, np.array([2.0, 2.0, 0.0]), rng=np.random.default_rng(0))
    assert view.image.shape == (160, 360, 3) and view.image.dtype == np.uint8
    donut = MirrorModel(size=400, inner_radius=30, outer_radius=190).donut(view.image, cam)
    assert donut.shape == (400, 400, 3)
    assert (
        donut[200, 200].sum() == 0 and donut[0, 0].sum() == 0
    )  # inside the inner radius / outside the ring
    assert donut[200, 100].sum() > 0
    with pytest.raises(InvalidInputError):
        PanoramicCamera(vfov=-1.0)
    with pytest.raises(InvalidInputError):
        PanoramicCamera(width=0)
