import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE2, SE3, SO3, angle_diff, circular_mean, wrap_angle

coord = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-np.pi + 1e-6, np.pi - 1e-6)
se2 = st.builds(SE2, coord, coord, st.floats(-10, 10))
rotvec = st.lists(st.floats(-1.8, 1.8), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) < np.pi - 1e-3
)
so3 = rotvec.map(SO3.exp)
se3 = st.builds(lambda r, t: SE3(r, t), so3, st.lists(coord, min_size=3, max_size=3))


def test_wrap_angle():
    assert wrap_angle(np.pi) == np.pi
    assert wrap_angle(-np.pi) == np.pi
    assert wrap_angle(3 * np.pi / 2) == pytest.approx(-np.pi / 2)
    np.testing.assert_allclose(angle_diff([0.1], [2 * np.pi - 0.1]), [0.2])
    assert circular_mean([np.pi - 0.1, -np.pi + 0.1]) == pytest.approx(np.pi)


@settings(max_examples=60, deadline=None)
@given(se2, se2, se2)
def test_se2_group_laws(a, b, c):
    assert ((a @ b) @ c).allclose(a @ (b @ c), 1e-7)
    assert (a @ a.inverse()).allclose(SE2(), 1e-9)
    assert SE2.exp(a.log()).allclose(a, 1e-7)
    p = np.array([[1.0, 2.0], [-3.0, 0.5]])
    np.testing.assert_allclose((a @ b).act(p), a.act(b.act(p)), atol=1e-9)
    np.testing.assert_allclose(a.as_matrix() @ b.as_matrix(), (a @ b).as_matrix(), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), angle)
def test_se2_log_exp(x, y, t):
    xi = np.array([x, y, t])
    np.testing.assert_allclose(SE2.exp(xi).log(), xi, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(se3, se3, se3)
def test_se3_group_laws(a, b, c):
    assert ((a @ b) @ c).allclose(a @ (b @ c), 1e-7)
    assert (a @ a.inverse()).allclose(SE3(), 1e-9)
    assert SE3.exp(a.log()).allclose(a, 1e-7)
    p = np.array([[1.0, 2.0, 3.0], [-3.0, 0.5, 0.0]])
    np.testing.assert_allclose((a @ b).act(p), a.act(b.act(p)), atol=1e-8)
    np.testing.assert_allclose(a.as_matrix() @ b.as_matrix(), (a @ b).as_matrix(), atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(rotvec, st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_se3_exp_log(phi, rho):
    xi = np.array([*rho, *phi])
    np.testing.assert_allclose(SE3.exp(xi).log(), xi, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(so3)
def test_so3_conversions(r):
    assert SO3.from_quat(r.as_quat()).allclose(r, 1e-9)
    assert SO3.from_rpy(*r.as_rpy()).allclose(r, 1e-9)
    assert SO3.from_matrix(r.matrix).allclose(r)
    assert r.as_quat()[3] >= 0


def test_so3_near_pi_and_zero():
    for v in ([np.pi, 0, 0], [0, np.pi - 1e-9, 0], [1e-12, 0, 0], [0, 0, 0]):
        r = SO3.exp(v)
        assert SO3.exp(r.log()).allclose(r, 1e-9)
    assert SO3.exp([0, 0, np.pi]).angle == pytest.approx(np.pi)


def test_adjoint():
    rng = np.random.default_rng(0)
    T = SE3.random(rng)
    xi = rng.normal(size=6) * 0.3
    assert (T @ SE3.exp(xi)).allclose(SE3.exp(T.adjoint() @ xi) @ T, 1e-9)
    T2 = SE2(1.0, -2.0, 0.7)
    xi2 = np.array([0.3, -0.1, 0.2])
    assert (T2 @ SE2.exp(xi2)).allclose(SE2.exp(T2.adjoint() @ xi2) @ T2, 1e-9)


def test_interpolation():
    a, b = SE2(0, 0, 0), SE2(2, 0, np.pi / 2)
    assert a.interpolate(b, 0).allclose(a) and a.interpolate(b, 1).allclose(b, 1e-9)
    mid = a.interpolate(b, 0.5)
    assert mid.theta == pytest.approx(np.pi / 4)
    r0, r1 = SO3.exp([0, 0, 0.2]), SO3.exp([0, 0, 1.0])
    assert r0.interpolate(r1, 0.5).allclose(SO3.exp([0, 0, 0.6]), 1e-12)
    A, B = SE3(r0, [0, 0, 0]), SE3(r1, [1, 2, 3])
    assert A.interpolate(B, 1.0).allclose(B, 1e-9)


def test_bad_input():
    with pytest.raises(InvalidInputError, match="rotation matrix"):
        SO3(np.ones((3, 3)))
    with pytest.raises(InvalidInputError, match="non-zero norm"):
        SO3.from_quat([0, 0, 0, 0])
    with pytest.raises(InvalidInputError, match="finite"):
        SE2(np.nan, 0, 0)
    with pytest.raises(InvalidInputError):
        SE3().act(np.zeros((4, 2)))
    r = SO3.from_matrix(np.eye(3) + 1e-3, orthonormalize=True)
    np.testing.assert_allclose(r.matrix @ r.matrix.T, np.eye(3), atol=1e-12)


def test_opencv_rt_round_trip():
    import cv2

    rvec = np.array([0.3, -0.2, 1.1])
    T = SE3.from_rt(rvec, [1, 2, 3])
    np.testing.assert_allclose(T.rotation.matrix, cv2.Rodrigues(rvec)[0], atol=1e-12)
    np.testing.assert_allclose(T.as_rt()[0], rvec, atol=1e-12)
    assert SE3.from_tum(T.as_tum()).allclose(T, 1e-12)
