import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor as SkGP
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel

from robopercept.core.errors import InvalidInputError
from robopercept.learn import GaussianProcessRegressor, SparseGPRegressor
from robopercept.learn.gp import kernel_matrix

RNG = np.random.default_rng(0)
X = RNG.uniform(-3, 3, (200, 2))
Y = np.sin(X[:, 0]) * np.cos(0.5 * X[:, 1]) + RNG.normal(0, 0.1, 200)


@pytest.mark.parametrize(
    ("kind", "sk"),
    [
        ("se", RBF),
        ("matern32", lambda **k: Matern(nu=1.5, **k)),
        ("matern52", lambda **k: Matern(nu=2.5, **k)),
    ],
)
def test_matches_sklearn_with_fixed_kernel(kind, sk):
    ours = GaussianProcessRegressor(
        kind,
        length_scale=[1.0, 2.0],
        signal_var=1.5,
        noise_var=0.05,
        optimize=False,
        normalize_y=False,
    ).fit(X, Y)
    kern = ConstantKernel(1.5, "fixed") * sk(
        length_scale=[1.0, 2.0], length_scale_bounds="fixed"
    ) + WhiteKernel(0.05, "fixed")
    ref = SkGP(kern, optimizer=None, normalize_y=False, alpha=0.0).fit(X, Y)
    Xt = RNG.uniform(-3, 3, (100, 2))
    m, s = ours.predict(Xt, return_std=True)
    mr, sr = ref.predict(Xt, return_std=True)
    np.testing.assert_allclose(m, mr, atol=1e-8)
    np.testing.assert_allclose(
        np.sqrt(s**2 + 0.05), sr, atol=1e-8
    )  # sklearn's std includes the white noise
    assert ours.log_marginal_likelihood() == pytest.approx(
        ref.log_marginal_likelihood_value_, abs=1e-6
    )


@pytest.mark.parametrize("kind", ["se", "matern32", "matern52"])
def test_analytic_gradient(kind):
    from scipy.optimize import approx_fprime

    gp = GaussianProcessRegressor(kind, length_scale=[1.0, 1.0], optimize=False).fit(X[:80], Y[:80])
    theta = np.log([0.7, 1.3, 1.2, 0.08])
    _, g = gp._nll(theta, gp._data)
    num = approx_fprime(theta, lambda t: gp._nll(t, gp._data, grad=False)[0], 1e-6)
    np.testing.assert_allclose(g, num, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("kind", ["se", "matern52"])
def test_analytic_gradient_heteroscedastic(kind):
    from scipy.optimize import approx_fprime

    noise = np.random.default_rng(5).uniform(0.5, 3.0, 80)
    gp = GaussianProcessRegressor(kind, length_scale=[1.0, 1.0], optimize=False).fit(
        X[:80], Y[:80], noise=noise
    )
    theta = np.log([0.7, 1.3, 1.2, 0.08])
    _, g = gp._nll(theta, gp._data)
    num = approx_fprime(theta, lambda t: gp._nll(t, gp._data, grad=False)[0], 1e-6)
    np.testing.assert_allclose(g, num, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("kind", ["se", "matern32"])
@pytest.mark.parametrize("hetero", [False, True])
def test_profiled_likelihood_is_the_full_one_at_the_optimal_scale(kind, hetero):
    """The fit optimises the LML with the signal variance profiled out: its value is the full
    LML at s2 = y^T K^-1 y / n, its gradient is analytic (finite differences) and the full
    gradient along the common scale of signal and noise vanishes there."""
    from scipy.optimize import approx_fprime

    noise = np.random.default_rng(5).uniform(0.5, 3.0, 80) if hetero else None
    gp = GaussianProcessRegressor(kind, length_scale=[1.0, 1.0], optimize=False).fit(
        X[:80], Y[:80], noise=noise
    )
    phi = np.log([0.7, 1.3, 0.08])
    seen: dict = {}
    f, g = gp._nll_profiled(phi, gp._data, seen)
    s2 = seen[phi.tobytes()]
    full_f, full_g = gp._nll(np.r_[phi[:2], np.log(s2), phi[2] + np.log(s2)], gp._data)
    assert f == pytest.approx(full_f, abs=1e-9)
    assert abs(full_g[2] + full_g[3]) < 1e-8
    np.testing.assert_allclose(g, np.r_[full_g[:2], full_g[3]], atol=1e-9)
    num = approx_fprime(phi, lambda t: gp._nll_profiled(t, gp._data, {})[0], 1e-6)
    np.testing.assert_allclose(g, num, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_profiled_fit_reaches_the_full_parametrisations_optimum(seed):
    """Same optimum (LML to 2e-3 nats, log hyperparameters to 0.02) as L-BFGS on all
    hyperparameters with scipy's default stopping rule, on three draws."""
    from scipy.optimize import minimize

    from robopercept.learn.gp import _LOG_BOUNDS

    rng = np.random.default_rng(seed)
    Xs = rng.uniform(-2, 2, (400, 3))
    ys = np.sin(Xs @ [1.0, 0.6, 0.3]) + 0.3 * np.cos(2 * Xs[:, 0]) + rng.normal(0, 0.1, 400)
    gp = GaussianProcessRegressor("se", length_scale=np.ones(3), n_restarts=0).fit(Xs, ys)
    th0 = np.log([1.0, 1.0, 1.0, 1.0, 0.1])
    ref = minimize(
        gp._nll, th0, args=(gp._data,), jac=True, method="L-BFGS-B", bounds=[_LOG_BOUNDS] * 5
    )
    assert -gp.log_marginal_likelihood() == pytest.approx(ref.fun, abs=2e-3)
    np.testing.assert_allclose(gp.theta_, ref.x, atol=0.02)


@pytest.mark.parametrize("kind", ["se", "matern52"])
def test_float32_inverse_keeps_the_gradient(monkeypatch, kind):
    """Above 256 points the gradient's K^-1 comes from float32 potri on the float64 factor
    when cond(K) < 1e8; against float64 throughout it agrees to 1e-5 of the gradient's scale,
    also with nearly noise-free data (cond ~ 1e6)."""
    import robopercept.learn.gp as gpmod

    rng = np.random.default_rng(4)
    Xs = rng.uniform(-2, 2, (600, 4))
    ys = np.sin(Xs @ [1.0, 0.7, 0.4, 0.2]) + rng.normal(0, 0.1, 600)
    gp = GaussianProcessRegressor(kind, length_scale=np.ones(4), optimize=False).fit(Xs, ys)
    for noise in (0.1, 1e-4):
        theta = np.log([0.5, 0.8, 1.2, 2.0, 1.0, noise])
        f32, g32 = gp._nll(theta, gp._data)
        with monkeypatch.context() as m:
            m.setattr(gpmod, "_FLOAT32_MIN_N", 10**9)
            f64, g64 = gp._nll(theta, gp._data)
        assert f32 == f64  # the value never leaves float64
        assert np.max(np.abs(g32 - g64)) <= 1e-5 * np.max(np.abs(g64))


def test_learns_known_hyperparameters():
    rng = np.random.default_rng(3)
    Xs = rng.uniform(0, 10, (600, 2))
    ls, sf, sn = np.array([1.5, 3.0]), 2.0, 0.05
    K = kernel_matrix("se", Xs, Xs, ls, sf) + sn * np.eye(600)
    ys = np.linalg.cholesky(K) @ rng.normal(size=600)
    gp = GaussianProcessRegressor(
        "se", length_scale=[1.0, 1.0], normalize_y=False, n_restarts=2
    ).fit(Xs, ys)
    np.testing.assert_allclose(gp.length_scale_, ls, rtol=0.2)
    assert gp.signal_var_ == pytest.approx(
        sf, rel=0.5
    )  # the amplitude is the hardest to pin down from one draw
    assert gp.noise_var_ == pytest.approx(sn, rel=0.2)


def test_degenerate_inputs_and_jitter():
    dup = np.repeat(X[:5], 4, axis=0)
    gp = GaussianProcessRegressor(noise_var=1e-20, optimize=False, normalize_y=False).fit(
        dup, np.repeat(Y[:5], 4)
    )
    assert (
        gp.status_ == "repaired_covariance"
        and "jitter" in gp.status_message_
        and np.all(np.isfinite(gp.predict(X[:5])))
    )
    const = GaussianProcessRegressor().fit(X[:20], np.full(20, 3.0))
    np.testing.assert_allclose(const.predict(X[20:30]), 3.0, atol=1e-6)
    one = GaussianProcessRegressor().fit(X[:1], Y[:1])
    assert one.predict(X[:1])[0] == pytest.approx(Y[0], abs=0.5)
    with pytest.raises(InvalidInputError, match="targets"):
        GaussianProcessRegressor().fit(X, Y[:10])
    with pytest.raises(InvalidInputError, match="finite"):
        GaussianProcessRegressor().fit(np.full((3, 2), np.nan), np.zeros(3))
    with pytest.raises(InvalidInputError, match="kernel"):
        GaussianProcessRegressor("linear", optimize=False).fit(X[:5], Y[:5])
    with pytest.raises(InvalidInputError, match="fit first"):
        GaussianProcessRegressor().predict(X)


def test_heteroscedastic_noise_widens_uncertainty():
    noise = np.where(X[:, 0] > 0, 1.0, 0.01)
    gp = GaussianProcessRegressor(
        length_scale=[1.0, 1.0], noise_var=1.0, optimize=False, normalize_y=False
    ).fit(X, Y, noise=noise)
    _, s = gp.predict(np.array([[2.0, 0.0], [-2.0, 0.0]]), return_std=True)
    assert s[0] > 2 * s[1]


def test_sparse_gp_close_to_exact():
    rng = np.random.default_rng(1)
    Xb = rng.uniform(-3, 3, (20000, 2))
    yb = np.sin(Xb[:, 0]) * np.cos(0.5 * Xb[:, 1]) + rng.normal(0, 0.1, len(Xb))
    Xt = rng.uniform(-3, 3, (500, 2))
    truth = np.sin(Xt[:, 0]) * np.cos(0.5 * Xt[:, 1])
    for method in ("vfe", "fitc"):
        sp = SparseGPRegressor(n_inducing=128, method=method, hyper_subset=500).fit(Xb, yb)
        m, s = sp.predict(Xt, return_std=True)
        assert np.sqrt(np.mean((m - truth) ** 2)) < 0.03, method
        assert np.all(s > 0) and np.all(s < 0.2)


def test_bad_hyperparameters_are_named():
    """Reliability D30: a NaN length scale or a wrong ARD length raised numpy errors."""
    from robopercept.errors import InvalidInputError
    from robopercept.learn.gp import GaussianProcessRegressor

    X, y = np.random.default_rng(0).normal(size=(20, 3)), np.zeros(20)
    for ls, pat in (
        (np.nan, "finite and positive"),
        ([1.0, 2.0], r"expected a scalar or 3 values"),
    ):
        with pytest.raises(InvalidInputError, match=pat):
            GaussianProcessRegressor(length_scale=ls, optimize=False).fit(X, y)


def test_targets_that_overflow_are_refused():
    """Reliability D16: a GP fitted on y x 1e300 predicted NaN with status ok."""
    from robopercept.errors import InvalidInputError
    from robopercept.learn.gp import GaussianProcessRegressor

    X = np.linspace(0, 1, 20)[:, None]
    m = GaussianProcessRegressor().fit(X, 1e100 * np.sin(X[:, 0])).predict(X)
    assert np.all(np.isfinite(m))
    with pytest.raises(InvalidInputError, match=r"y: values up to 8.41e\+299 overflow"):
        GaussianProcessRegressor().fit(X, 1e300 * np.sin(X[:, 0]))


def test_exact_gp_point_cap_fails_fast():
    """Reliability caps: 10^6 points failed inside numpy; the cap names itself and the way out."""
    from robopercept.errors import InvalidInputError
    from robopercept.learn.gp import GaussianProcessRegressor

    X = np.zeros((30, 1))
    with pytest.raises(
        InvalidInputError, match=r"30 points exceed max_points=20 .* SparseGPRegressor"
    ):
        GaussianProcessRegressor(max_points=20).fit(X, np.zeros(30))
    assert GaussianProcessRegressor().get_params()["max_points"] == 20_000
