"""EKF and UKF: agreement with the linear KF, angle handling, statuses, and a 10^5-step soak."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.errors import InvalidInputError, ShapeError
from robopercept.filters import (
    ExtendedKalmanFilter,
    KalmanFilter,
    MerweSigmaPoints,
    UnscentedKalmanFilter,
    compiled,
    ekf_predict,
    ekf_update,
    kf_predict,
    kf_update,
    ukf_predict,
    ukf_update,
)
from robopercept.geometry.angles import wrap_angle


def _linear_problem(seed: int = 0):
    rng = np.random.default_rng(seed)
    F = np.array([[1.0, 0.1], [0.0, 1.0]])
    Q = np.diag([1e-3, 1e-2])
    H = np.array([[1.0, 0.0]])
    R = np.array([[0.05]])
    return rng, F, Q, H, R


def test_ekf_and_ukf_equal_kf_on_a_linear_model() -> None:
    rng, F, Q, H, R = _linear_problem()
    x0, P0 = np.array([0.0, 1.0]), np.eye(2)
    kf = KalmanFilter(x0, P0)
    ekf = ExtendedKalmanFilter(x0, P0)
    ukf = UnscentedKalmanFilter(x0, P0)
    for _ in range(50):
        z = rng.normal(size=1)
        kf.predict(F, Q)
        ekf.predict(lambda x: F @ x, F, Q)
        ukf.predict(lambda s: s @ F.T, Q)
        kf.update(z, H, R)
        ekf.update(z, lambda x: H @ x, H, R)
        ukf.update(z, lambda s: s @ H.T, R)
    assert np.allclose(ekf.x, kf.x, atol=1e-12) and np.allclose(ekf.P, kf.P, atol=1e-12)
    assert np.allclose(ukf.x, kf.x, atol=1e-9) and np.allclose(ukf.P, kf.P, atol=1e-9)


def test_classes_agree_with_the_pure_functions() -> None:
    rng, F, Q, H, R = _linear_problem(1)
    x, P = np.zeros(2), np.eye(2)
    ekf = ExtendedKalmanFilter(x, P)
    pts = MerweSigmaPoints(2)
    ux, uP = x.copy(), P.copy()
    ukf = UnscentedKalmanFilter(x, P, pts)
    kx, kP = x[None], P[None]
    kf = KalmanFilter(x, P)
    for _ in range(20):
        z = rng.normal(size=1)
        x, P = ekf_predict(x, P, F @ x, F, Q)
        r = ekf_update(x, P, z, H @ x, H, R)
        x, P = r.x, r.P
        ekf.predict(lambda v: F @ v, F, Q)
        ekf.update(z, lambda v: H @ v, H, R)
        ux, uP = ukf_predict(ux, uP, lambda s: s @ F.T, Q, pts)
        ru = ukf_update(ux, uP, z, lambda s: s @ H.T, R, pts)
        ux, uP = ru.x, ru.P
        ukf.predict(lambda s: s @ F.T, Q)
        ukf.update(z, lambda s: s @ H.T, R)
        kx, kP = kf_predict(kx, kP, F, Q[None])
        kx, kP = kf_update(kx, kP, z[None], H, R[None])[:2]
        kf.predict(F, Q)
        kf.update(z, H, R)
    assert np.array_equal(ekf.x, x) and np.array_equal(ekf.P, P)
    assert np.array_equal(ukf.x, ux) and np.array_equal(ukf.P, uP)
    # the single filter and the batched functions share the math, not the operation order
    assert np.allclose(kf.x, kx[0], rtol=0, atol=1e-12) and np.allclose(
        kf.P, kP[0], rtol=0, atol=1e-12
    )


def test_ukf_averages_headings_across_pi() -> None:
    """Sigma points straddling +-pi: a plain weighted mean gives ~0, the circular mean pi."""

    def mean_fn(s: np.ndarray, w: np.ndarray) -> np.ndarray:
        return np.array([np.arctan2(w @ np.sin(s[:, 0]), w @ np.cos(s[:, 0]))])

    def res(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return wrap_angle(a - b)

    def add(a: np.ndarray, d: np.ndarray) -> np.ndarray:
        return wrap_angle(a + d)

    pts = MerweSigmaPoints(1)
    x, P = ukf_predict(
        np.array([np.pi - 0.01]),
        np.array([[0.04]]),
        lambda s: s + 0.02,
        np.array([[1e-4]]),
        pts,
        state_mean=mean_fn,
        state_residual=res,
        add=add,
    )
    assert abs(wrap_angle(x[0] - (np.pi + 0.01))) < 1e-6
    assert abs(P[0, 0] - 0.0401) < 1e-6
    r = ukf_update(
        x,
        P,
        np.array([-np.pi + 0.02]),
        lambda s: s,
        np.array([[0.01]]),
        pts,
        z_mean=mean_fn,
        residual=res,
        state_residual=res,
        add=add,
    )
    assert r.status == "ok" and abs(r.innovation[0] - 0.01) < 1e-6


def test_statuses_nonfinite_gate_singular() -> None:
    x, P = np.zeros(2), np.eye(2)
    H = np.eye(2)
    r = ekf_update(x, P, np.array([np.nan, 0.0]), x, H, np.eye(2))
    assert r.status == "skipped_nonfinite" and np.array_equal(r.x, x)
    r = ekf_update(x, P, np.array([100.0, 0.0]), x, H, np.eye(2), gate=13.8)
    assert r.status == "gated" and r.nis > 13.8
    r = ekf_update(x, np.zeros((2, 2)), np.zeros(2), x, H, -np.eye(2))
    assert r.status == "singular_innovation"
    r = ukf_update(x, P, np.array([np.inf, 0.0]), lambda s: s, np.eye(2), MerweSigmaPoints(2))
    assert r.status == "skipped_nonfinite"


def test_bad_covariance_shapes_raise() -> None:
    with pytest.raises(ShapeError, match=r"expected shape \(3, 3\)"):
        ExtendedKalmanFilter(np.zeros(3), np.eye(2))
    with pytest.raises(InvalidInputError, match="NaN"):
        UnscentedKalmanFilter(np.zeros(2), np.array([[1.0, np.nan], [np.nan, 1.0]]))
    with pytest.raises(ShapeError, match="H"):
        ekf_update(np.zeros(2), np.eye(2), np.zeros(1), np.zeros(1), np.eye(2), np.eye(1))
    # a wrong-shaped R or Q would broadcast into garbage on the numpy path and read out of
    # bounds in the compiled kernel: both are refused up front
    with pytest.raises(ShapeError, match="R and P"):
        ekf_update(np.zeros(2), np.eye(2), np.zeros(1), np.zeros(1), np.eye(1, 2), np.ones(1))
    with pytest.raises(ShapeError, match="F and Q"):
        ekf_predict(np.zeros(2), np.eye(2), np.zeros(2), np.eye(2), np.ones(2))


def _pd_sym(P: np.ndarray) -> bool:
    asym = np.max(np.abs(P - P.T)) / max(np.max(np.abs(P)), 1e-300)
    return bool(asym <= 1e-9 and np.all(np.linalg.eigvalsh(P) > 0))


@pytest.mark.parametrize("path", ["compiled", "numpy"])
def test_soak_ekf_and_ukf_stay_symmetric_positive_definite(
    path: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """10^5 steps each of a nonlinear range-bearing model with NaN/Inf measurements, huge time
    gaps (process noise 1e8) and near-singular measurement noise (1e-14), through the compiled
    kernels (when numba is installed) and the numpy path."""
    if path == "compiled" and not compiled.AVAILABLE:
        pytest.skip("numba not installed (pip install robopercept[fast])")
    if path == "numpy":
        monkeypatch.setattr(compiled, "AVAILABLE", False)
    rng = np.random.default_rng(0)
    lm = np.array([5.0, 3.0])

    def h(x: np.ndarray) -> np.ndarray:
        d = lm - x[:2]
        return np.array([np.hypot(*d), np.arctan2(d[1], d[0]) - x[2]])

    def H(x: np.ndarray) -> np.ndarray:
        d = lm - x[:2]
        q = d @ d
        r = np.sqrt(q)
        return np.array([[-d[0] / r, -d[1] / r, 0.0], [d[1] / q, -d[0] / q, -1.0]])

    def res(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        o = np.asarray(a - b, dtype=float).copy()
        o[..., 1] = wrap_angle(o[..., 1])
        return o

    def hs(s: np.ndarray) -> np.ndarray:
        d = lm - s[:, :2]
        return np.column_stack([np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0]) - s[:, 2]])

    n = 100_000
    ekf = ExtendedKalmanFilter(np.zeros(3), np.eye(3) * 0.1)
    ukf = UnscentedKalmanFilter(np.zeros(3), np.eye(3) * 0.1)
    kinds = rng.integers(0, 20, size=n)
    bad_e = bad_u = 0
    for k in range(n):
        q = 1e8 if kinds[k] == 0 else 1e-4  # a huge gap now and then
        Q = np.diag([q, q, min(q, 1.0)])
        ekf.predict(ekf.x, np.eye(3), Q)
        if k % 5 == 0:  # UKF is slower: predict/update every 5th step, 2x10^4 of each
            ukf.predict(lambda s: s, Q)
        z = h(np.zeros(3)) + rng.normal(size=2) * [0.1, 0.01]
        R = np.diag([0.01, 1e-4])
        if kinds[k] == 1:
            z[0] = np.nan
        elif kinds[k] == 2:
            z[1] = np.inf
        elif kinds[k] == 3:
            R = np.diag([1e-14, 1e-14])  # near-singular
        ekf.update(z, h, H, R, residual=res)
        if k % 5 == 0:
            ukf.update(z, hs, R, residual=res)
            bad_u += not _pd_sym(ukf.P)
        bad_e += not _pd_sym(ekf.P)
        assert np.all(np.isfinite(ekf.x))
    assert bad_e == 0 and bad_u == 0
    assert ekf.status["skipped_nonfinite"] > 0.05 * n
    assert np.all(np.isfinite(ukf.x))


def test_broken_models_are_not_silently_filtered() -> None:
    """Reliability D3/D4: NaN from h(x) is skipped with a status, NaN/Inf from f, F or Q and a
    negative-variance Q raise, non-PSD or NaN initial states are refused."""
    H, R = np.eye(2), np.eye(2)
    ekf = ExtendedKalmanFilter(np.zeros(2), np.eye(2))
    r = ekf.update(np.ones(2), lambda x: np.array([np.nan, 0.0]), lambda x: H, R)
    assert r.status == "skipped_nonfinite" and np.all(np.isfinite(ekf.x))
    with pytest.raises(InvalidInputError, match="NaN/Inf"):
        ekf.predict(lambda x: x * np.nan, np.eye(2), np.eye(2) * 0.1)
    kf = KalmanFilter(np.zeros(2), np.eye(2))
    with pytest.raises(InvalidInputError, match="NaN/Inf"):
        kf.predict(np.eye(2), np.full((2, 2), np.nan))
    with pytest.raises(InvalidInputError, match="NaN/Inf"):
        kf.predict(np.array([[np.inf, 0.0], [0.0, 1.0]]), np.eye(2))
    with pytest.raises(InvalidInputError, match="positive semi-definite"):
        kf.predict(np.eye(2), -0.5 * np.eye(2))
    assert np.all(np.isfinite(kf.P)) and np.allclose(kf.P, np.eye(2))  # state untouched
    ukf = UnscentedKalmanFilter(np.zeros(2), np.eye(2))
    with pytest.raises(InvalidInputError, match="positive semi-definite"):
        ukf.predict(lambda s: s, -0.45 * np.eye(2))
    r = ukf.update(np.ones(2), lambda s: s * np.nan, R)
    assert r.status == "skipped_nonfinite"
    for bad_P in (-np.eye(2), np.array([[1.0, 2.0], [2.0, 1.0]])):
        with pytest.raises(InvalidInputError, match="positive semi-definite"):
            KalmanFilter(np.zeros(2), bad_P)
    with pytest.raises(InvalidInputError, match="NaN"):
        KalmanFilter(np.array([np.nan, 0.0]), np.eye(2))


def test_sigma_point_parameters_are_checked():
    """Reliability D30: alpha 0 or n 0 divided by zero inside the first predict."""
    for bad in (
        {"n": 0},
        {"n": 2, "alpha": 0.0},
        {"n": 2, "beta": float("nan")},
        {"n": 1, "kappa": -1.0},
    ):
        with pytest.raises(InvalidInputError, match="MerweSigmaPoints"):
            MerweSigmaPoints(**bad)


def test_wrong_shapes_and_lists_are_handled():
    """Reliability D30: an h(x) of the wrong shape, an hx/R of the wrong shape and R/F given as
    lists raised ValueError/AttributeError from numpy."""
    from robopercept.errors import ShapeError

    x, P = np.zeros(2), np.eye(2)
    with pytest.raises(ShapeError, match=r"h\(x\): expected shape \(2,\)"):
        ekf_update(x, P, np.ones(2), np.zeros(3), np.eye(2), np.eye(2))
    r = ekf_update(x, P, np.ones(2), [0.0, 0.0], [[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]])
    assert r.status == "ok"
    _, Pp = ekf_predict(x, P, x, [[1.0, 0.0], [0.0, 1.0]], [[0.1, 0.0], [0.0, 0.1]])
    assert np.allclose(Pp, 1.1 * np.eye(2))
    pts = MerweSigmaPoints(2)
    with pytest.raises(ShapeError, match="hx"):
        ukf_update(x, P, np.ones(2), lambda s: s[:, :1], np.eye(2), pts)
    with pytest.raises(ShapeError, match="R"):
        ukf_update(x, P, np.ones(2), lambda s: s, np.eye(3), pts)
