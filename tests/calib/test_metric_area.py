import numpy as np
import pytest

from robopercept.calib.metric_area import (
    area_fronto,
    area_on_plane,
    common_normal,
    fit_reference_scale,
    polygon_area_px,
    quad_normal,
)
from robopercept.calib.synthetic import default_camera
from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3, SO3


def _rect(cam, T, w=1.2, h=0.8):
    c = np.array([[-w / 2, -h / 2, 0], [w / 2, -h / 2, 0], [w / 2, h / 2, 0], [-w / 2, h / 2, 0]])
    uv, ok = cam.project(T.act(c))
    assert ok.all()
    return uv


@pytest.mark.parametrize("yaw", [0.0, 0.5, -0.6])
def test_area_on_plane_exact_at_any_angle(yaw):
    cam = default_camera()
    T = SE3(SO3.from_rpy(0.05, yaw, 0.02), [0.1, -0.05, 5.0])  # rectangle's plane, camera frame
    uv = _rect(cam, T)
    n = T.rotation.matrix[:, 2]
    z = float(n @ T.translation / n[2])  # depth of the plane along the optical axis
    assert area_on_plane(uv, cam, z, -n) == pytest.approx(0.96, rel=1e-9)
    assert area_on_plane(uv, cam, z) == pytest.approx(0.96, rel=1e-6)  # normal from the quad
    np.testing.assert_allclose(abs(quad_normal(uv, cam) @ n), 1.0, atol=1e-9)
    assert abs(
        common_normal([uv, _rect(cam, T @ SE3(translation=[0.8, 0.5, 0]), 0.5, 0.5)], cam) @ n
    ) == pytest.approx(1.0, abs=1e-9)
    fronto = area_fronto(polygon_area_px(uv), z, cam.fx, cam.fy)
    if yaw == 0.0:
        assert fronto == pytest.approx(0.96, rel=0.03)  # distortion and the small roll only
    else:
        assert abs(fronto - 0.96) / 0.96 > 0.05


def test_reference_scale_and_errors():
    a = np.array([1000.0, 4000.0])
    z = np.array([4.0, 2.0])
    m = 2e-5 * a * z**2
    assert fit_reference_scale(a, z, m) == pytest.approx(2e-5)
    with pytest.raises(InvalidInputError):
        fit_reference_scale([], [], [])
    with pytest.raises(InvalidInputError, match="distance"):
        area_on_plane(np.zeros((4, 2)), default_camera(), -1.0)
