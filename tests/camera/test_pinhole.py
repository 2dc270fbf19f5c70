import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robopercept.camera import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.testing import check_camera_model

# the OpenCV sample camera (strong barrel distortion) and a mild one
REAL = PinholeCamera(
    [[536.07, 0, 342.37], [0, 536.02, 235.54], [0, 0, 1]],
    [-0.2651, -0.0467, 0.0018, -0.0003, 0.2523],
    (640, 480),
)
MILD = PinholeCamera(
    [[800.0, 0, 640.0], [0, 790.0, 360.0], [0, 0, 1]],
    [0.05, -0.02, 0.001, 0.0005, 0.0],
    (1280, 720),
)
IDEAL = PinholeCamera([[500.0, 0, 320.0], [0, 500.0, 240.0], [0, 0, 1]], np.zeros(5), (640, 480))
CRIT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-15)


def _points(cam, n, seed=0):
    rng = np.random.default_rng(seed)
    w, h = cam.size
    uv = np.stack([rng.uniform(0, w - 1, n), rng.uniform(0, h - 1, n)], 1)
    return cam.unproject(uv, rng.uniform(0.2, 20.0, n))


@pytest.mark.parametrize("cam", [REAL, MILD, IDEAL])
def test_project_matches_opencv(cam):
    p = _points(cam, 100_000)
    uv, valid = cam.project(p)
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), cam.K, cam.dist)
    assert valid.all()
    assert np.abs(uv - ref.reshape(-1, 2)).max() < 1e-6


@pytest.mark.parametrize("cam", [REAL, MILD, IDEAL])
def test_undistort_points_matches_opencv(cam):
    rng = np.random.default_rng(1)
    w, h = cam.size
    uv = np.stack([rng.uniform(0, w - 1, 100_000), rng.uniform(0, h - 1, 100_000)], 1)
    ours, ok = cam.undistort_points(uv)
    ref = cv2.undistortPoints(
        uv.reshape(-1, 1, 2), cam.K, cam.dist, R=None, P=cam.K, criteria=CRIT
    ).reshape(-1, 2)
    assert ok.all()
    assert np.abs(ours - ref).max() < 1e-6
    # and it is the exact inverse of the distortion model
    back, _ = cam.project(np.concatenate([cam.normalize(uv), np.ones((len(uv), 1))], 1))
    assert np.abs(back - uv).max() < 1e-8


@settings(max_examples=50, deadline=None)
@given(st.floats(0, 639), st.floats(0, 479), st.floats(0.05, 100.0))
def test_unproject_project_round_trip(u, v, d):
    p = REAL.unproject([[u, v]], d)
    uv, valid = REAL.project(p)
    assert valid[0]
    np.testing.assert_allclose(uv[0], [u, v], atol=1e-6)


@pytest.mark.parametrize("cam", [REAL, MILD, IDEAL])
def test_camera_contract(cam):
    check_camera_model(cam)


def test_validity_masks():
    uv, valid = IDEAL.project([[0, 0, -1.0], [0, 0, 1.0], [10.0, 0, 1.0], [0, 0, 0]])
    assert valid.tolist() == [False, True, False, False]
    assert np.isnan(uv[0]).all()
    # strongly distorted lens: a point far outside the field of view folds back into the image
    # with the raw polynomial; the mask must reject it
    fold = PinholeCamera(REAL.K, [-0.4, 0.0, 0, 0, 0], (640, 480))
    p = np.array([[1.5, 0.0, 1.0]])  # r = 1.5 beyond the monotonic radius sqrt(1/1.2)
    uv, valid = fold.project(p)
    assert fold.in_image(uv)[0] and not valid[0]


def test_bearing_and_fov():
    rays = IDEAL.bearing([[320, 240], [820, 240]])
    np.testing.assert_allclose(rays[0], [0, 0, 1])
    np.testing.assert_allclose(rays[1], np.array([1, 0, 1]) / np.sqrt(2))
    hfov, _vfov = IDEAL.fov()
    assert hfov == pytest.approx(2 * np.arctan(320 / 500), abs=0.01)


def test_undistort_image_straightens_lines():
    cam = PinholeCamera(REAL.K, REAL.dist, REAL.size)
    img = np.full((480, 640), 255, np.uint8)
    # draw the distorted image of a straight 3-D line y = 0.25 z
    x = np.linspace(-0.6, 0.6, 2000)
    uv, ok = cam.project(np.stack([x, np.full_like(x, 0.25), np.ones_like(x)], 1))
    for u, v in uv[ok]:
        img[round(v), round(u)] = 0
    und = cam.undistort_image(img)
    rows, cols = np.nonzero(und < 128)
    fit = np.polyfit(cols, rows, 1)
    assert np.abs(np.polyval(fit, cols) - rows).max() <= 1.5
    assert cam.undistort_image(img) is not und  # cached maps, fresh output
    with pytest.raises(InvalidInputError, match="expected 640x480"):
        cam.undistort_image(np.zeros((10, 10), np.uint8))


def test_scaled():
    half = MILD.scaled(0.5)
    p = _points(MILD, 100)
    np.testing.assert_allclose(
        (MILD.project(p)[0] + 0.5) * 0.5 - 0.5, half.project(p)[0], atol=1e-9
    )


def test_bad_input():
    with pytest.raises(InvalidInputError, match="focal"):
        PinholeCamera([[0, 0, 1], [0, 1, 1], [0, 0, 1]])
    with pytest.raises(InvalidInputError, match="rational"):
        PinholeCamera(IDEAL.K, [0.1] * 8)
    with pytest.raises(InvalidInputError, match="size"):
        PinholeCamera(IDEAL.K, size=(0, 5))
    with pytest.raises(InvalidInputError, match="depth"):
        IDEAL.unproject(np.zeros((3, 2)), np.ones(2))
    with pytest.raises(InvalidInputError, match="finite"):
        IDEAL.project([[np.nan, 0, 1]])
    assert PinholeCamera(IDEAL.K, [0.1, 0, 0, 0]).dist.tolist() == [0.1, 0, 0, 0, 0]


def test_scaled_refuses_bad_factors():
    for f in (np.nan, 0.0, -2.0, np.inf):
        with pytest.raises(InvalidInputError, match="factor"):
            MILD.scaled(f)
