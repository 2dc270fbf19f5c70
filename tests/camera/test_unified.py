"""Unified (Mei) catadioptric model: agreement with cv2.omnidir, round trips, panorama maps,
and calibration on synthetic views (known truth) and on real catadioptric images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.calib.omnidir import calibrate_omnidir, calibrate_omnidir_from_points
from robopercept.camera.unified import UnifiedCamera
from robopercept.errors import CalibrationError, InvalidInputError
from robopercept.geometry import SO3

K = np.array([[390.0, 0.0, 629.4], [0.0, 391.7, 430.7], [0.0, 0.0, 1.0]])
D = np.array([-0.052, 0.0126, 0.002, -0.003])
CAM = UnifiedCamera(K, 0.958, D, (1280, 960))


def test_projection_matches_opencv_and_bearing_inverts_it() -> None:
    rng = np.random.default_rng(0)
    P = rng.normal(size=(5000, 3))
    P[:, 2] = np.abs(P[:, 2]) * 0.5 + 0.1
    uv, ok = CAM.project(P)
    ref, _ = cv2.omnidir.projectPoints(
        P.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, CAM.xi, D.reshape(1, 4)
    )
    assert np.max(np.abs(uv - ref.reshape(-1, 2))) < 1e-9
    assert ok.mean() > 0.9
    rays = CAM.bearing(uv[ok])
    unit = P[ok] / np.linalg.norm(P[ok], axis=1)[:, None]
    assert np.max(np.abs(rays - unit)) < 1e-9
    fwd = rays[:, 2] > 0  # unproject takes z depth: defined for forward rays only
    back, _ = CAM.project(CAM.unproject(uv[ok][fwd], 3.0))
    assert np.max(np.abs(back - uv[ok][fwd])) < 1e-8
    side = CAM.project(np.array([[1.0, 0.0, -0.1]]))  # a point 96 deg off the axis is imaged
    assert side[1][0] and np.isnan(CAM.unproject(side[0], 3.0)).all()


def test_unified_camera_contract() -> None:
    """The camera contract (z-depth unproject, round trips, analytic Jacobians) on the mirror."""
    from robopercept.testing import check_camera_model

    check_camera_model(CAM, n=1000)


def test_invalid_parameters_raise() -> None:
    with pytest.raises(InvalidInputError, match="xi"):
        UnifiedCamera(K, -0.5, D, (10, 10))
    with pytest.raises(InvalidInputError, match=r"k1, k2, p1, p2"):
        UnifiedCamera(K, 1.0, np.zeros(5), (10, 10))


def test_panorama_maps_put_azimuths_in_their_columns() -> None:
    """A donut whose pixels hold their own ray azimuth, unwarped: column j reads azimuth_j."""
    w, h = CAM.size
    uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = CAM.bearing(np.column_stack([uu.ravel(), vv.ravel()]))
    az = np.arctan2(rays[:, 1], rays[:, 0]).reshape(h, w).astype(np.float32)
    cosz, sinz = np.cos(az), np.sin(az)  # remap the unit vector, not the wrapping angle
    W = 360
    mx, my = CAM.panorama_maps(W, np.array([0.3, 0.0, -0.3]))
    c = cv2.remap(cosz, mx, my, cv2.INTER_LINEAR, borderValue=np.nan)
    s = cv2.remap(sinz, mx, my, cv2.INTER_LINEAR, borderValue=np.nan)
    got = np.arctan2(s, c)
    want = -np.pi + 2 * np.pi * np.arange(W) / W
    err = np.angle(np.exp(1j * (got - want[None])))
    ok = np.isfinite(err)
    assert ok.mean() > 0.9
    assert np.max(np.abs(err[ok])) * W / (2 * np.pi) < 0.5  # within half a column


def _synthetic_views(n: int = 10, noise: float = 0.2, seed: int = 0):
    rng = np.random.default_rng(seed)
    obj = np.zeros((54, 3))
    obj[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 0.04
    objs, imgs = [], []
    while len(objs) < n:
        az = rng.uniform(-np.pi, np.pi)
        R = (
            SO3.exp([rng.normal(0, 0.3), rng.normal(0, 0.3), az]).matrix
            @ SO3.exp([1.2, 0, 0]).matrix
        )
        center = np.array([np.cos(az), np.sin(az), 0.1]) * rng.uniform(0.4, 0.7)
        P = (obj - obj.mean(0)) @ R.T + center
        uv, ok = CAM.project(P)
        if not ok.all():
            continue
        objs.append(obj)
        imgs.append(uv + rng.normal(0, noise, uv.shape))
    return objs, imgs


def test_calibration_recovers_a_known_camera() -> None:
    objs, imgs = _synthetic_views(16)
    res = calibrate_omnidir_from_points(objs, imgs, CAM.size)
    assert res.rms_px < 0.3  # noise 0.2 px
    # f, xi and k1 trade off in the Mei model (measured: f 396.5 vs 390, xi 0.98 vs 0.96); the
    # generalised focal length f (1 + xi) and the centre are well determined
    gamma = np.diag(res.camera.K)[:2] * (1 + res.camera.xi)
    assert np.allclose(gamma, np.diag(K)[:2] * (1 + CAM.xi), rtol=0.05)
    assert np.allclose(res.camera.K[:2, 2], K[:2, 2], atol=3.0)
    assert abs(res.camera.xi - CAM.xi) < 0.1
    # what matters: fresh rays at the boards' elevations land where the true model puts them
    az = np.linspace(-np.pi, np.pi, 72)
    for el in (0.0, 0.1, 0.2):
        r = np.column_stack(
            [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.full(72, np.sin(el))]
        )
        a, oka = res.camera.project(r)
        b, okb = CAM.project(r)
        assert np.max(np.abs(a - b)[oka & okb]) < 1.5
    with pytest.raises(CalibrationError, match="at least 3 views"):
        calibrate_omnidir_from_points(objs[:2], imgs[:2], CAM.size)


def test_calibration_on_real_catadioptric_images() -> None:
    d = need_dataset("omnidir_catadioptric")
    res = calibrate_omnidir(d)
    assert len(res.used) >= 11  # the classic detector misses 09.jpg; the sector detector finds it
    assert res.rms_px < 0.8  # OpenCV's sample pipeline (classic detector, 11 views): 0.88 px
    assert 0.7 < res.camera.xi < 1.2
    assert abs(res.camera.K[0, 2] - 640) < 30 and abs(res.camera.K[1, 2] - 480) < 70
    assert np.all(res.per_view_rms_px < 2.0)
