"""Motion and measurement models: analytic Jacobians against central finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3, SO3
from robopercept.geometry.angles import wrap_angle
from robopercept.slam.models import (
    BearingElevationModel,
    BearingOnlyModel,
    OdometryMotionModel,
    PinholePixelModel,
    RangeBearingModel,
    VelocityMotionModel,
    depth_from_height,
    triangulate_rays,
)


def _fd(f, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((f(x + d) - f(x - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


STATES = np.array([[0.3, -0.2, 0.4], [1.0, 2.0, -2.9], [-1.0, 0.5, 3.1]])


@pytest.mark.parametrize("state", STATES)
def test_odometry_model_jacobians(state: np.ndarray) -> None:
    m = OdometryMotionModel()
    u = np.array([0.1, 0.5, -0.2])
    G, V = m.jacobians(state, u)
    g = lambda x: m.predict(x, u)[0]  # noqa: E731
    G_fd = _fd(g, state)
    G_fd[2] = np.array([0, 0, 1.0])
    assert np.allclose(G[0], G_fd, atol=1e-7)
    v = lambda uu: m.predict(state, uu)[0]  # noqa: E731
    assert np.allclose(V[0], _fd(v, u), atol=1e-7)


@pytest.mark.parametrize("w", [0.5, 0.0])
def test_velocity_model_jacobians(w: float) -> None:
    m = VelocityMotionModel()
    s, u, dt = STATES[0], np.array([0.8, w]), 0.5
    G, V = m.jacobians(s, u, dt)
    assert np.allclose(G[0], _fd(lambda x: m.predict(x, u, dt)[0], s), atol=1e-6)
    assert np.allclose(V[0], _fd(lambda uu: m.predict(s, uu, dt)[0], u, 1e-3), atol=1e-5)


def test_range_bearing_and_bearing_only_jacobians_and_inverse() -> None:
    m = RangeBearingModel()
    lm = np.array([[3.0, 1.0], [-2.0, 4.0], [0.5, -3.0]])
    Hx, Hm = m.jacobians(STATES, lm)
    for i in range(3):

        def hx(x: np.ndarray, i: int = i) -> np.ndarray:
            z = m.predict(x, lm[i])[0]
            z[1] = wrap_angle(z[1] - m.predict(STATES[i], lm[i])[0, 1])
            return z

        def hm(p: np.ndarray, i: int = i) -> np.ndarray:
            z = m.predict(STATES[i], p)[0]
            z[1] = wrap_angle(z[1] - m.predict(STATES[i], lm[i])[0, 1])
            return z

        assert np.allclose(Hx[i], _fd(hx, STATES[i]), atol=1e-7)
        assert np.allclose(Hm[i], _fd(hm, lm[i]), atol=1e-7)
    z = m.predict(STATES, lm)
    back, J = m.inverse(STATES, z)
    assert np.allclose(back, lm, atol=1e-12)
    for i in range(3):
        assert np.allclose(
            J[i], _fd(lambda zz, i=i: m.inverse(STATES[i], zz)[0][0], z[i]), atol=1e-6
        )
    b = BearingOnlyModel()
    bx, bm = b.jacobians(STATES, lm)
    assert np.allclose(bx, Hx[:, 1:]) and np.allclose(bm, Hm[:, 1:])
    assert np.allclose(b.residual(np.array([np.pi - 0.01]), np.array([-np.pi + 0.01])), -0.02)


def test_bearing_only_triangulation() -> None:
    b = BearingOnlyModel()
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.3], [2.0, 0.5, -0.2]])
    lm = np.array([4.0, 3.0])
    z = b.predict(poses, np.tile(lm, (3, 1)))[:, 0]
    p, _ = b.triangulate(poses, z)
    assert np.allclose(p, lm, atol=1e-9)
    # covariance matches the scatter of noisy triangulations
    rng = np.random.default_rng(0)
    pts = np.array([b.triangulate(poses, z + rng.normal(0, 0.01, 3))[0] for _ in range(3000)])
    pts = pts[np.isfinite(pts).all(axis=1)]
    Cn = BearingOnlyModel(0.01).triangulate(poses, z)[1]
    assert np.allclose(np.cov(pts.T), Cn, rtol=0.2, atol=1e-5)
    behind, _ = b.triangulate(poses, z + np.pi)
    assert np.all(np.isnan(behind))


def test_pinhole_pixel_model_jacobians_with_distortion() -> None:
    cam = PinholeCamera(
        np.array([[500.0, 0, 320], [0, 510.0, 240], [0, 0, 1]]),
        [0.1, -0.05, 0.001, 0.002, 0.01],
        (640, 480),
    )
    optical = SO3(np.column_stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]]).astype(float))
    m = PinholePixelModel(cam, SE3(optical, [0.1, 0.0, 0.5]))
    lm = np.array([[4.0, 0.5, 1.0], [3.0, -1.0, 0.2]])
    st = np.array([[0.2, 0.1, 0.05], [0.0, 0.3, -0.1]])
    Hx, Hm = m.jacobians(st, lm)
    for i in range(2):
        assert np.allclose(
            Hx[i], _fd(lambda x, i=i: m.predict(x, lm[i])[0], st[i]), rtol=1e-5, atol=1e-4
        )
        assert np.allclose(
            Hm[i], _fd(lambda p, i=i: m.predict(st[i], p)[0], lm[i]), rtol=1e-5, atol=1e-4
        )
    uv = m.predict(st, lm)
    assert np.all((uv > 0) & (uv < [640, 480]))


def test_fastslam2_proposal_equals_the_dense_joint_gaussian() -> None:
    """The batched information-form proposal and its marginal likelihood (matrix determinant
    lemma) against an EKF update and the dense joint Gaussian over all sightings."""
    from scipy.stats import multivariate_normal

    from robopercept.slam.fastslam import FastSlam

    rng = np.random.default_rng(0)
    sm = RangeBearingModel(0.15, 0.03)
    fs = FastSlam(np.zeros(3), 4, 2, OdometryMotionModel(), sm, rng)
    Xh = rng.normal(size=(4, 3)) * 0.1
    A = rng.normal(size=(4, 3, 3)) * 0.1
    P = A @ A.transpose(0, 2, 1) + 1e-3 * np.eye(3)
    fs._Xhat, fs._Pm = Xh.copy(), P.copy()
    k = 3
    mu = rng.uniform(2, 5, size=(4, k, 2))
    Sg = np.tile(np.eye(2) * 0.01, (4, k, 1, 1))
    z = np.column_stack([rng.uniform(2, 5, k), rng.uniform(-1, 1, k)])
    y, Hx, _, Q, Qi, ld = fs._innov(
        np.repeat(Xh, k, 0), mu.reshape(-1, 2), Sg.reshape(-1, 2, 2), np.tile(z, (4, 1))
    )
    ll = fs._proposal(
        y.reshape(4, k, 2),
        Hx.reshape(4, k, 2, 3),
        Qi.reshape(4, k, 2, 2),
        ld.reshape(4, k),
        np.ones((4, k), bool),
    )
    for m in range(4):
        H = Hx.reshape(4, k, 2, 3)[m].reshape(2 * k, 3)
        Qb = np.zeros((2 * k, 2 * k))
        for j in range(k):
            Qb[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = Q.reshape(4, k, 2, 2)[m, j]
        S = H @ P[m] @ H.T + Qb
        yy = y.reshape(4, k, 2)[m].ravel()
        Kg = P[m] @ H.T @ np.linalg.inv(S)
        assert ll[m] == pytest.approx(multivariate_normal(np.zeros(2 * k), S).logpdf(yy), abs=1e-9)
        assert np.allclose(fs._Xhat[m], Xh[m] + Kg @ yy, atol=1e-12)
        assert np.allclose(fs._Pm[m], P[m] - Kg @ S @ Kg.T, atol=1e-12)


def test_models_implement_the_protocols() -> None:
    """The plug-in protocols of types/ are what the estimators use: our models implement them."""
    from robopercept.slam.models import (
        BearingOnlyModel,
        OdometryMotionModel,
        PinholePixelModel,
        RangeBearingModel,
        VelocityMotionModel,
    )
    from robopercept.types import MeasurementModel, MotionModel

    assert isinstance(OdometryMotionModel(), MotionModel)
    assert isinstance(VelocityMotionModel(), MotionModel)
    assert isinstance(RangeBearingModel(), MeasurementModel)
    assert isinstance(BearingOnlyModel(), MeasurementModel)
    cam = PinholeCamera([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]], np.zeros(5), (640, 480))
    assert isinstance(PinholePixelModel(cam), MeasurementModel)


def test_bearing_elevation_model_jacobians_and_convention() -> None:
    optical = SO3(np.column_stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]]).astype(float))
    m = BearingElevationModel(SE3(optical, [0.1, 0.05, 1.0]))
    lm = np.array([[4.0, 1.5, 1.6], [3.0, -1.0, 0.2], [0.5, 2.0, 1.0]])
    st = np.array([[0.2, 0.1, 0.05], [0.0, 0.3, -0.1], [0.1, 0.0, 1.2]])
    Hx, Hm = m.jacobians(st, lm)
    for i in range(3):
        assert np.allclose(
            Hx[i], _fd(lambda x, i=i: m.predict(x, lm[i])[0], st[i]), rtol=1e-5, atol=1e-6
        )
        assert np.allclose(
            Hm[i], _fd(lambda p, i=i: m.predict(st[i], p)[0], lm[i]), rtol=1e-5, atol=1e-6
        )
    # a landmark to the left and above the camera has positive bearing and elevation
    z = m.predict(np.zeros(3), np.array([3.0, 1.0, 2.0]))[0]
    assert z[0] == pytest.approx(np.arctan2(0.95, 2.9), abs=1e-12)
    assert z[1] == pytest.approx(np.arctan2(1.0, np.hypot(2.9, 0.95)), abs=1e-12)


def test_pixel_rays_pass_through_the_landmark() -> None:
    cam = PinholeCamera(
        np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]), np.zeros(5), (640, 480)
    )
    optical = SO3(np.column_stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]]).astype(float))
    m = PinholePixelModel(cam, SE3(optical, [0.1, 0.0, 1.0]))
    st = np.array([[0.0, 0.0, 0.3], [1.0, -0.5, 0.6]])
    lm = np.array([4.0, 2.0, 0.75])
    c, d = m.rays(st, m.predict(st, np.tile(lm, (2, 1))))
    for k in range(2):
        v = lm - c[k]
        assert np.linalg.norm(np.cross(v, d[k])) < 1e-9 and v @ d[k] > 0
    x, _ = triangulate_rays(c, d, 1e-3)
    assert np.allclose(x, lm, atol=1e-9)


def test_two_view_triangulation_is_consistent_with_its_covariance() -> None:
    """A bearing-only landmark initialised from two noisy views lies inside its predicted
    covariance: the NEES over 2000 trials is chi-square(3) (mean and 95 % coverage)."""
    from scipy.stats import chi2

    rng = np.random.default_rng(3)
    lm = np.array([5.0, 1.0, 0.8])
    c = np.array([[0.0, 0.0, 1.0], [1.0, -0.4, 1.0]])
    sig = 2e-3
    nees = []
    for _ in range(2000):
        d = lm - c
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        # perturb each ray by an isotropic angular error of sigma sig per axis
        d = d + rng.normal(0.0, sig, size=d.shape)
        x, C = triangulate_rays(c, d, sig)
        e = x - lm
        nees.append(e @ np.linalg.solve(C, e))
    nees = np.array(nees)
    assert 2.7 < nees.mean() < 3.4
    assert 0.93 < np.mean(nees < chi2.ppf(0.95, 3)) < 0.97
    assert np.all(np.isnan(triangulate_rays(c, -(lm - c), sig)[0]))  # behind the cameras
    assert np.all(np.isnan(triangulate_rays(c[:1], (lm - c)[:1], sig)[0]))  # one view


def test_depth_from_known_height() -> None:
    z, var = depth_from_height(np.array([100.0, 50.0]), 1.5, 500.0, 1.0)
    assert np.allclose(z, [7.5, 15.0])
    assert np.allclose(np.sqrt(var), z * np.sqrt(2) / [100.0, 50.0])
    with pytest.raises(InvalidInputError, match="height_px"):
        depth_from_height(np.array([0.0]), 1.5, 500.0)


def test_inverse_depth_model_jacobians_and_point() -> None:
    from robopercept.slam.models import InverseDepthPixelModel

    cam = PinholeCamera(
        np.array([[500.0, 0, 320], [0, 510.0, 240], [0, 0, 1]]),
        [0.1, -0.05, 0.001, 0.002, 0.01],
        (640, 480),
    )
    optical = SO3(np.column_stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]]).astype(float))
    T = SE3(optical, [0.1, 0.05, 0.8])
    idp = InverseDepthPixelModel(cam, T)
    pix = PinholePixelModel(cam, T)
    st = np.array([[0.2, 0.1, 0.05], [0.0, 0.3, -0.1]])
    uv = np.array([[300.0, 250.0], [350.0, 200.0]])
    y, Jx, Ju = idp.initial(st, uv, 0.25)
    assert np.allclose(idp.predict(st, y), uv, atol=1e-6)  # a new landmark re-projects
    assert np.all(Jx[:, 5] == 0) and np.all(Ju[:, 5] == 0)  # rho comes from the prior alone
    for i in range(2):
        assert np.allclose(
            Jx[i], _fd(lambda x, i=i: idp.initial(x, uv[i], 0.25)[0][0], st[i]), atol=1e-5
        )
    # the same point from another pose: the inverse-depth and the xyz models agree
    y[:, 5] = [0.2, 0.4]
    p, Jp = idp.to_xyz(y)
    st2 = st + np.array([[0.3, -0.2, 0.1], [0.2, 0.1, 0.05]])
    assert np.allclose(idp.predict(st2, y), pix.predict(st2, p), atol=1e-8)
    Hx, Hm = idp.jacobians(st2, y)
    for i in range(2):
        assert np.allclose(Hx[i], _fd(lambda x, i=i: idp.predict(x, y[i])[0], st2[i]), atol=1e-4)
        assert np.allclose(Hm[i], _fd(lambda m, i=i: idp.predict(st2[i], m)[0], y[i]), atol=1e-3)
        assert np.allclose(Jp[i], _fd(lambda m: idp.to_xyz(m)[0][0], y[i]), atol=1e-5)
    # a point at infinity (rho = 0) still projects, along its first ray's direction
    y[:, 5] = 0.0
    assert np.all(np.isfinite(idp.predict(st2, y))) and np.all(np.isnan(idp.to_xyz(y)[0]))


def test_inverse_depth_rho_curvature_is_the_second_order_term() -> None:
    """The added covariance is ``uv'' uv''^T var^2 / 2`` with ``uv''`` the pixel's second
    derivative in ``rho`` (central differences; exact for a distortion-free camera); it grows
    as the camera moves along the first ray, and vanishes at the anchor."""
    from robopercept.slam.models import InverseDepthPixelModel

    optical = SO3(np.column_stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]]).astype(float))
    T = SE3(optical, [0.1, 0.05, 0.8])
    for dist in ([0.0] * 5, [0.1, -0.05, 0.001, 0.002, 0.01]):
        cam = PinholeCamera(
            np.array([[500.0, 0, 320], [0, 510.0, 240], [0, 0, 1]]), dist, (640, 480)
        )
        idp = InverseDepthPixelModel(cam, T)
        st = np.array([[0.0, 0.0, 0.0], [0.1, -0.2, 0.2]])
        y, _, _ = idp.initial(st, np.array([[330.0, 250.0], [300.0, 230.0]]), 0.2)
        moved = st + np.array([[2.0, 0.1, 0.0], [1.5, -0.3, 0.05]])  # along the rays
        var = np.array([0.04, 0.09])
        C = idp.rho_curvature_cov(moved, y, var)
        h = 1e-4
        for i in range(2):
            lo, hi = y[i].copy(), y[i].copy()
            lo[5] -= h
            hi[5] += h
            u2 = (
                idp.predict(moved[i], hi)[0]
                - 2 * idp.predict(moved[i], y[i])[0]
                + idp.predict(moved[i], lo)[0]
            ) / h**2
            want = 0.5 * np.outer(u2, u2) * var[i] ** 2
            tol = 1e-4 if dist[0] == 0 else 0.1  # distortion bends the ratio a little (5 %)
            assert np.allclose(C[i], want, rtol=tol, atol=1e-9), (C[i], want)
        assert np.all(np.linalg.eigvalsh(C) >= -1e-12) and np.trace(C[0]) > 1.0
        # at the anchor the pixel is the ray's, whatever rho: no curvature
        assert np.allclose(idp.rho_curvature_cov(st, y, var), 0.0, atol=1e-12)


def test_range_bearing_one_pose_fast_path_equals_the_batched_path() -> None:
    """One pose and one landmark take a scalar path; it equals the array path (which a batch
    of two takes) to round-off, wrap-around included."""
    rng = np.random.default_rng(8)
    model = RangeBearingModel(0.1, 0.02)
    for _ in range(500):
        x = rng.normal(0, 4, 3)
        x[2] = rng.uniform(-4, 4)
        m = rng.normal(0, 6, 2)
        batch = model.predict(np.stack([x, x]), np.stack([m, m]))[:1]
        one = model.predict(x, m)
        assert one.shape == (1, 2)
        d = one - batch
        d[:, 1] = wrap_angle(d[:, 1])
        assert np.abs(d).max() < 1e-12
        Hx1, Hm1 = model.jacobians(x, m)
        Hx2, Hm2 = model.jacobians(np.stack([x, x]), np.stack([m, m]))
        assert Hx1.shape == (1, 2, 3) and Hm1.shape == (1, 2, 2)
        assert np.allclose(Hx1, Hx2[:1], rtol=0, atol=1e-15)
        assert np.allclose(Hm1, Hm2[:1], rtol=0, atol=1e-15)
        z = model.predict(x, m)[0] + rng.normal(0, [0.1, 3.0])
        r1 = model.residual(z, batch[0])
        r2 = model.residual(np.stack([z, z]), np.stack([batch[0], batch[0]]))[0]
        assert np.array_equal(r1, r2) and -np.pi < r1[1] <= np.pi
    R = model.R
    assert not R.flags.writeable and R is model.R  # built once, shared read-only
    assert np.array_equal(R, np.diag([0.1**2, 0.02**2]))


def test_odometry_one_pose_fast_path_equals_the_batched_path() -> None:
    """One pose and a (3,) control take scalar paths for predict, Jacobians and the control
    covariance; they equal the array paths (standing still and heading wrap-around included)."""
    rng = np.random.default_rng(9)
    model = OdometryMotionModel(alpha=(0.1, 0.02, 0.03, 0.04), time_var=(0.01, 0.02, 0.03))
    for k in range(500):
        x = rng.normal(0, 4, 3)
        x[2] = rng.uniform(-np.pi, np.pi)
        u = np.zeros(3) if k % 10 == 0 else rng.normal(0, [1.0, 0.5, 2.0])
        dt = float(rng.uniform(0, 2))
        one = model.predict(x, u)
        assert one.shape == (1, 3) and -np.pi < one[0, 2] <= np.pi
        np.testing.assert_allclose(one, model.predict(np.stack([x, x]), u)[:1], rtol=0, atol=1e-12)
        G1, V1 = model.jacobians(x, u, dt)
        G2, V2 = model.jacobians(np.stack([x, x]), u, dt)
        np.testing.assert_allclose(G1, G2[:1], rtol=0, atol=1e-15)
        np.testing.assert_allclose(V1, V2[:1], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(
            model.noise_cov(u, dt), np.diag(model.noise_var(u, np.asarray(dt)))
        )
