"""The compiled (numba) filter step gives the numpy path's results and statuses."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.filters import KalmanFilter, compiled, ekf_predict, ekf_update
from robopercept.geometry.angles import wrap_angle

pytestmark = pytest.mark.skipif(
    not compiled.AVAILABLE, reason="numba not installed (pip install robopercept[fast])"
)


@pytest.fixture
def numpy_path(monkeypatch: pytest.MonkeyPatch):
    """Run the body with the compiled kernels switched off."""

    def run(fn, *a, **kw):
        with monkeypatch.context() as m:
            m.setattr(compiled, "AVAILABLE", False)
            return fn(*a, **kw)

    return run


def _spd(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T + 0.1 * np.eye(n))


def _same(a, b) -> None:
    assert a.status == b.status
    np.testing.assert_allclose(a.x, b.x, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-9, atol=1e-12 * np.abs(b.P).max())
    np.testing.assert_allclose(a.innovation, b.innovation, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a.S, b.S, rtol=1e-12)
    np.testing.assert_allclose(a.nis, b.nis, rtol=1e-9)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 9, 16, 20])
@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_update_and_predict_equal_the_numpy_path(n: int, m: int, numpy_path) -> None:
    rng = np.random.default_rng(10 * n + m)
    for _ in range(5):
        x, P = rng.normal(size=n), _spd(rng, n)
        H, R = rng.normal(size=(m, n)), _spd(rng, m, 0.1)
        z, zh = rng.normal(size=m), H @ x
        _same(ekf_update(x, P, z, zh, H, R), numpy_path(ekf_update, x, P, z, zh, H, R))
        F, Q = np.eye(n) + 0.1 * rng.normal(size=(n, n)), _spd(rng, n, 1e-3)
        _, Pa = ekf_predict(x, P, F @ x, F, Q)
        _, Pb = numpy_path(ekf_predict, x, P, F @ x, F, Q)
        np.testing.assert_allclose(Pa, Pb, rtol=1e-12, atol=1e-15)
        assert np.array_equal(Pa, Pa.T)


def test_statuses_equal_the_numpy_path(numpy_path) -> None:
    rng = np.random.default_rng(3)
    x, P, H = np.zeros(3), _spd(rng, 3), rng.normal(size=(2, 3))
    R = np.eye(2) * 0.01
    cases = [
        (np.array([np.nan, 0.0]), H @ x, H, R, None),  # skipped_nonfinite (z)
        (np.zeros(2), np.array([0.0, np.inf]), H, R, None),  # skipped_nonfinite (h(x))
        (np.array([50.0, -50.0]), H @ x, H, R, 13.8),  # gated
        (np.zeros(2), H @ x, np.zeros((2, 3)), -R, None),  # singular_innovation
        (np.zeros(2), H @ x, H, R, 1e9),  # ok under a wide gate
    ]
    for z, zh, Hc, Rc, gate in cases:
        a = ekf_update(x, P, z, zh, Hc, Rc, gate=gate)
        b = numpy_path(ekf_update, x, P, z, zh, Hc, Rc, gate=gate)
        assert a.status == b.status
        if a.applied:
            _same(a, b)
        else:  # state unchanged, and the same innovation / S / NIS reported
            assert a.x is x and a.P is P and b.x is x
            np.testing.assert_array_equal(a.innovation, b.innovation)
            np.testing.assert_array_equal(a.S, b.S)
            assert np.array_equal(a.nis, b.nis, equal_nan=True)
    # a huge prior hit by near-exact measurements: round-off leaves the posterior indefinite
    # and both paths repair it the same way
    P = np.diag([1e12, 1e12, 1.0])
    H, R = np.eye(2, 3), np.eye(2) * 1e-14
    a = ekf_update(np.zeros(3), P, np.ones(2), np.zeros(2), H, R)
    b = numpy_path(ekf_update, np.zeros(3), P, np.ones(2), np.zeros(2), H, R)
    assert a.status == b.status and a.applied
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9)
    assert np.all(np.linalg.eigvalsh(a.P) > 0)


def test_angle_residual_and_add_are_used(numpy_path) -> None:
    x, P = np.array([0.0, 0.0, 3.1]), np.eye(3) * 0.1
    H, R = np.array([[0.0, 0.0, 1.0]]), np.array([[0.01]])
    z, zh = np.array([-3.1]), np.array([3.1])

    def res(a, b):
        return wrap_angle(a - b)

    def add(a, d):
        o = a + d
        o[2] = wrap_angle(o[2])
        return o

    a = ekf_update(x, P, z, zh, H, R, residual=res, add=add)
    b = numpy_path(ekf_update, x, P, z, zh, H, R, residual=res, add=add)
    _same(a, b)
    assert abs(a.innovation[0] - (2 * np.pi - 6.2)) < 1e-12 and abs(a.x[2]) <= np.pi


def test_kalman_filter_class_equals_the_numpy_path(numpy_path) -> None:
    rng = np.random.default_rng(5)
    F = np.eye(4)
    F[0, 2] = F[1, 3] = 0.1
    H, Q, R = np.eye(2, 4), np.eye(4) * 1e-3, np.eye(2) * 0.05
    a, b = KalmanFilter(np.zeros(4), np.eye(4)), KalmanFilter(np.zeros(4), np.eye(4))
    statuses = []
    for k in range(300):
        z = rng.normal(size=2)
        if k % 37 == 0:
            z[1] = np.nan
        a.predict(F, Q)
        numpy_path(b.predict, F, Q)
        statuses.append((a.update(z, H, R).status, numpy_path(b.update, z, H, R).status))
    assert all(s == t for s, t in statuses) and a.skipped == b.skipped == 9
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-9)
    np.testing.assert_allclose(a.nis, b.nis, rtol=1e-9)


def test_other_array_types_fall_back_or_compile() -> None:
    """Integer and non-contiguous arrays give the float64 result."""
    rng = np.random.default_rng(8)
    P = _spd(rng, 4)
    H = np.eye(4, dtype=np.int64)[:2]
    R = np.asfortranarray(np.eye(2) * 0.5)
    r = ekf_update(np.zeros(4), P, np.ones(2), np.zeros(2), H, R)
    s = ekf_update(np.zeros(4), P, np.ones(2), np.zeros(2), H.astype(float), np.eye(2) * 0.5)
    _same(r, s)
