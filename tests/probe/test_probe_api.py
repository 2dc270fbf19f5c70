"""Probe replay, areas "Filters" (FIL, 14 cases) and "GP" (GP, 5): the Python API given NaN,
non-positive-definite covariances, wrong shapes and types, degenerate sigma-point parameters,
broken likelihoods, and Gaussian-process inputs at the edges."""

from __future__ import annotations

import time

import numpy as np
import pytest
from tests.probe._harness import api_clean, api_error

from robopercept.errors import RoboperceptError
from robopercept.filters import (
    ExtendedKalmanFilter,
    KalmanFilter,
    MerweSigmaPoints,
    ParticleFilter,
    UnscentedKalmanFilter,
    kf_update,
    pf_update,
    resample,
)
from robopercept.learn.gp import GaussianProcessRegressor

H, R = np.eye(2), np.eye(2)


def test_fil01_nan_or_none_measurement_is_skipped() -> None:
    for z in (np.array([np.nan, 1.0]), None):
        kf = KalmanFilter(np.zeros(2), np.eye(2))
        r = kf.update(z, H, R)
        assert str(r.status) == "skipped_nonfinite" and np.all(kf.x == 0)


def test_fil02_negative_or_nan_r_and_nan_h_leave_the_state() -> None:
    for Hb, Rb in ((H, -np.eye(2)), (H, np.full((2, 2), np.nan)), (np.full((2, 2), np.nan), R)):
        kf = KalmanFilter(np.zeros(2), np.eye(2))
        r = kf.update(np.ones(2), Hb, Rb)
        assert str(r.status) != "ok" and np.all(np.isfinite(kf.x)) and np.all(kf.x == 0)


def test_fil03_asymmetric_r_and_column_z_are_documented() -> None:
    kf = KalmanFilter(np.zeros(2), np.eye(2))
    r = kf.update(np.ones((2, 1, 1)), H, np.array([[1.0, 0.2], [0.0, 1.0]]))
    assert str(r.status) == "ok" and np.allclose(kf.P, kf.P.T)


@pytest.mark.parametrize(
    "P", [np.full((2, 2), np.nan), np.array([[1.0, 0.5], [0.0, 1.0]]), np.eye(3)]
)
def test_fil04_bad_initial_covariance(P: np.ndarray) -> None:
    api_error(lambda: KalmanFilter(np.zeros(2), P), "P")


def test_fil05_negative_p_and_nan_x() -> None:
    api_error(lambda: KalmanFilter(np.zeros(2), -np.eye(2)), "positive semi-definite")
    api_error(lambda: KalmanFilter(np.array([np.nan, 0.0]), np.eye(2)), "NaN")
    api_error(lambda: ExtendedKalmanFilter(np.array([np.nan, 0.0]), np.eye(2)), "NaN")
    api_error(lambda: UnscentedKalmanFilter(np.zeros(2), -np.eye(2)), "positive semi-definite")


def test_fil06_predict_with_nan_q_inf_f_or_overflowing_p() -> None:
    kf = KalmanFilter(np.zeros(2), np.eye(2))
    api_error(lambda: kf.predict(np.eye(2), np.full((2, 2), np.nan)), "NaN/Inf")
    api_error(lambda: kf.predict(np.array([[np.inf, 0], [0, 1.0]]), np.eye(2)), "NaN/Inf")
    big = KalmanFilter(np.zeros(2), np.eye(2) * 1e300)
    api_error(lambda: big.predict(np.eye(2) * 1e10, np.eye(2)), "NaN/Inf")
    assert np.allclose(kf.P, np.eye(2))


def test_fil07_ekf_model_returning_nan() -> None:
    ekf = ExtendedKalmanFilter(np.zeros(2), np.eye(2))
    r = ekf.update(np.ones(2), lambda x: np.array([np.nan, 0.0]), lambda x: H, R)
    assert str(r.status) == "skipped_nonfinite" and np.all(np.isfinite(ekf.x))
    api_error(lambda: ekf.predict(lambda x: x * np.nan, np.eye(2), np.eye(2) * 0.1), "NaN/Inf")


def test_fil08_ukf_negative_q() -> None:
    ukf = UnscentedKalmanFilter(np.zeros(2), np.eye(2))
    api_error(lambda: ukf.predict(lambda s: s, -0.45 * np.eye(2)), "positive semi-definite")
    assert np.allclose(ukf.P, np.eye(2))


def test_fil09_wrong_shapes_and_types() -> None:
    kf = KalmanFilter(np.zeros(2), np.eye(2))
    bad = [
        lambda: kf.update(np.ones(2), np.eye(3), R),
        lambda: kf.update(np.ones(2), H, np.eye(3)),
        lambda: kf.update(np.ones(3), H, R),
        lambda: kf.predict(np.eye(3), np.eye(3)),
        lambda: kf.predict("F", np.eye(2)),
        lambda: kf.update("z", H, R),
    ]
    for fn in bad:
        api_error(fn)
    ekf = ExtendedKalmanFilter(np.zeros(2), np.eye(2))
    api_error(lambda: ekf.update(np.ones(2), lambda x: np.zeros(3), lambda x: H, R), "h(x)")
    ukf = UnscentedKalmanFilter(np.zeros(2), np.eye(2))
    api_error(lambda: ukf.update(np.ones(2), lambda s: s, np.eye(3)), "R")
    r = kf.update([1.0, 1.0], [[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]])  # lists work
    assert str(r.status) == "ok"


def test_fil10_batched_update_with_nan_and_negative_r() -> None:
    x, P = np.zeros((3, 2)), np.tile(np.eye(2), (3, 1, 1))
    z = np.array([[1.0, 1.0], [np.nan, 0.0], [1.0, 1.0]])
    Rb = np.tile(np.eye(2), (3, 1, 1))
    r = kf_update(x, P, z, H, Rb)
    assert [str(s) for s in r.status] == ["ok", "skipped_nonfinite", "ok"]
    Rb[2] = -np.eye(2)
    r = api_clean(lambda: kf_update(x, P, np.ones((3, 2)), H, Rb))
    if r is not None:
        assert str(r.status[2]) != "ok" and np.all(np.isfinite(r.x))


@pytest.mark.parametrize("kw", [{"n": 2, "alpha": 0.0}, {"n": 2, "alpha": float("nan")}, {"n": 0}])
def test_fil11_sigma_point_parameters(kw: dict) -> None:
    api_error(lambda: MerweSigmaPoints(**kw), "MerweSigmaPoints")


def test_fil12_particle_likelihoods_all_minus_inf_nan_empty_bad_method() -> None:
    rng = np.random.default_rng(0)
    lw = np.full(4, -np.log(4))
    for ll in (np.full(4, -np.inf), np.full(4, np.nan)):
        out, st = pf_update(lw, ll)
        assert str(st) == "all_zero_likelihood" and np.allclose(out, lw)
    api_error(lambda: ParticleFilter(np.zeros((0, 2)), rng), "states")
    api_error(lambda: resample(lw, rng, "magic"), "method")
    api_error(lambda: ParticleFilter(np.zeros((4, 2)), rng, method="magic"), "method")


def test_fil13_plus_inf_likelihood_and_nan_states() -> None:
    lw = np.full(4, -np.log(4))
    out, _st = pf_update(lw, np.array([np.inf, np.inf, 0.0, -np.inf]))
    assert np.allclose(np.exp(out), [0.5, 0.5, 0.0, 0.0])
    rng = np.random.default_rng(0)
    api_error(lambda: ParticleFilter(np.full((4, 2), np.nan), rng), "states")


def test_fil14_a_huge_time_step_fifty_times() -> None:
    kf = KalmanFilter(np.zeros(2), np.eye(2))
    dt = 1e5
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]) * 1e-3
    for _ in range(50):
        try:
            kf.predict(F, Q)
        except RoboperceptError:
            break  # refused once it would overflow: documented
        kf.update(np.array([1.0]), np.array([[1.0, 0.0]]), np.eye(1))
    assert np.all(np.isfinite(kf.x)) and np.all(np.isfinite(kf.P))


# ---- GP ----------------------------------------------------------------------------------

X = np.linspace(0, 1, 20)[:, None]
Y = np.sin(6 * X[:, 0])


def test_gp01_eighteen_bad_fit_and_predict_inputs() -> None:
    gp = GaussianProcessRegressor().fit(X, Y)
    bad_fit = [
        (None, Y),
        (X, None),
        ("x", Y),
        (X, "y"),
        (np.zeros((0, 1)), np.zeros(0)),
        (X, Y[:5]),
        (X[:, 0, None, None], Y),
        (np.full_like(X, np.nan), Y),
        (X, np.full_like(Y, np.inf)),
        (X.astype(complex), Y),
    ]
    for a, b in bad_fit:
        api_error(lambda a=a, b=b: GaussianProcessRegressor().fit(a, b))
    bad_predict = [
        None,
        "x",
        np.zeros((3, 2)),
        np.full((3, 1), np.nan),
        np.zeros((2, 1, 1)),
        np.zeros(0),
    ]
    for q in bad_predict:
        api_error(lambda q=q: gp.predict(q))
    api_error(lambda: GaussianProcessRegressor().predict(X), "fit")
    api_error(lambda: GaussianProcessRegressor(kernel="rbf-ish").fit(X, Y), "kernel")


def test_gp02_one_point_constant_duplicates_huge_length_scale_work() -> None:
    for a, b, kw in (
        (X[:1], Y[:1], {}),
        (X, np.full(20, 3.0), {}),
        (np.repeat(X[:5], 4, axis=0), np.repeat(Y[:5], 4), {}),
        (X, Y, {"length_scale": 1e6, "optimize": False}),
    ):
        m, s = GaussianProcessRegressor(**kw).fit(a, b).predict(X, return_std=True)
        assert np.all(np.isfinite(m)) and np.all(np.isfinite(s)) and np.all(s >= 0)


def test_gp03_nan_length_scale_wrong_ard_huge_x() -> None:
    X3 = np.random.default_rng(0).normal(size=(20, 3))
    api_error(
        lambda: GaussianProcessRegressor(length_scale=np.nan, optimize=False).fit(X3, Y), "length"
    )
    api_error(
        lambda: GaussianProcessRegressor(length_scale=[1.0, 2.0], optimize=False).fit(X3, Y),
        "3 values",
    )
    api_error(lambda: GaussianProcessRegressor().fit(X * 1e300, Y), "X")


def test_gp04_targets_times_1e300() -> None:
    api_error(lambda: GaussianProcessRegressor().fit(X, Y * 1e300), "overflow")


def test_gp05_a_million_points_fail_fast_naming_the_cap() -> None:
    Xm = np.zeros((1_000_000, 1))
    t = time.perf_counter()
    msg = api_error(lambda: GaussianProcessRegressor().fit(Xm, np.zeros(1_000_000)), "max_points")
    assert time.perf_counter() - t < 2 and "SparseGPRegressor" in msg
