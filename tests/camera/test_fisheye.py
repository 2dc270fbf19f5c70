"""Fisheye (Kannala–Brandt) camera: cv2.fisheye agreement, the camera contract with analytic
Jacobians, validity beyond the monotonic angle, YAML round trip, and calibration on rendered
views with known truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robopercept.camera import FisheyeCamera, load_camera, save_camera
from robopercept.errors import InvalidInputError
from robopercept.testing import check_camera_model

K = np.array([[300.0, 0.0, 322.0], [0.0, 300.6, 237.5], [0.0, 0.0, 1.0]])
D = np.array([0.02, -0.01, 0.003, -0.0005])
CAM = FisheyeCamera(K, D, (640, 480))
T265 = FisheyeCamera(
    [[285.7, 0, 425.1], [0, 286.1, 399.4], [0, 0, 1]],
    [-0.0077, 0.0435, -0.0413, 0.0079],
    (848, 800),
)


@pytest.mark.parametrize("cam", [CAM, T265, FisheyeCamera(K, np.zeros(4), (640, 480))])
def test_projection_matches_cv2_fisheye(cam: FisheyeCamera) -> None:
    rng = np.random.default_rng(1)
    p = rng.uniform(-3, 3, (4000, 3))
    p[:, 2] = rng.uniform(0.05, 3, 4000)
    uv, _ = cam.project(p)
    ref, _ = cv2.fisheye.projectPoints(p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.D)
    assert np.abs(uv - ref.reshape(-1, 2)).max() < 1e-9
    _, valid = cam.project(p)
    rays = cam.bearing(uv[valid])
    und = cv2.fisheye.undistortPoints(uv[valid].reshape(-1, 1, 2), cam.K, cam.D).reshape(-1, 2)
    assert np.abs(rays[:, :2] / rays[:, 2:] - und).max() < 1e-9


@pytest.mark.parametrize("cam", [CAM, T265])
def test_camera_contract(cam: FisheyeCamera) -> None:
    check_camera_model(cam, n=1500)


def test_wide_angles_and_fold_back() -> None:
    """Points beyond 90 deg still project (equidistant model); beyond the angle where theta_d
    stops growing they are invalid, and so is the backward axis."""
    side = np.array([[1.0, 0.0, -0.2]])  # 101 deg from the axis
    wide = FisheyeCamera([[150.0, 0, 320], [0, 150, 240], [0, 0, 1]], np.zeros(4), (640, 480))
    uv, ok = wide.project(side)
    assert ok[0] and abs(np.hypot(*(uv[0] - [320, 240])) - 150 * np.arctan2(1.0, -0.2)) < 1e-9
    fold = FisheyeCamera(K, [-0.3, 0.0, 0.0, 0.0], (640, 480))  # theta_d peaks at 1.054 rad
    assert abs(fold.theta_max - np.sqrt(1 / 0.9)) < 1e-12
    t = 1.2
    _, ok2 = fold.project(np.array([[np.sin(t), 0.0, np.cos(t)]]))
    assert not ok2[0]
    assert not CAM.project(np.array([[0.0, 0.0, -1.0]]))[1][0]


def test_bad_parameters_and_yaml_round_trip(tmp_path) -> None:
    with pytest.raises(InvalidInputError, match="k1, k2, k3, k4"):
        FisheyeCamera(K, np.zeros(5), (640, 480))
    with pytest.raises(InvalidInputError, match="no skew"):
        FisheyeCamera([[300.0, 1.0, 320], [0, 300, 240], [0, 0, 1]], D, (640, 480))
    p = save_camera(CAM, tmp_path / "fisheye.yaml")
    back = load_camera(p)
    assert isinstance(back, FisheyeCamera) and back.allclose(CAM, 1e-12)
    assert "equidistant" in p.read_text()


def test_calibration_on_rendered_fisheye_views() -> None:
    """20 rendered views with known truth: focal length within 0.3 %, RMS below 0.35 px."""
    from robopercept.calib import calibrate_chessboard
    from robopercept.calib.synthetic import render_board_views

    views = render_board_views(20, camera=CAM, seed=0)
    res = calibrate_chessboard(views.images, (9, 6), 0.025, names=views.names, model="fisheye")
    assert isinstance(res.camera, FisheyeCamera) and len(res.used) >= 18
    fx_err = abs(res.camera.fx - CAM.fx) / CAM.fx
    fy_err = abs(res.camera.fy - CAM.fy) / CAM.fy
    assert max(fx_err, fy_err) < 0.003, (fx_err, fy_err)
    assert res.rms_px < 0.35 and res.ok
    assert abs(res.camera.cx - CAM.cx) < 1.0 and abs(res.camera.cy - CAM.cy) < 1.0
    # std devs from our Jacobians: the truth lies within 4 sigma
    assert abs(res.camera.fx - CAM.fx) < 4 * res.std["fx"] + 1e-3
    assert set(res.metrics()) >= {"k1", "k2", "k3", "k4", "std_k4", "rms_px"}
