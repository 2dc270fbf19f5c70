import numpy as np
from scipy import stats

from robopercept.filters import kf_predict, kf_update


def _cv(dt=1.0):
    F = np.array([[1, dt], [0, 1.0]])
    Q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]) * 0.01
    return F, Q, np.array([[1.0, 0.0]]), np.array([[0.25]])


def test_batched_equals_single_and_is_consistent():
    F, Q, H, R = _cv()
    rng = np.random.default_rng(0)
    n, steps = 200, 100
    truth = np.zeros((n, 2))
    truth[:, 1] = rng.normal(0, 1, n)
    x = np.zeros((n, 2))
    P = np.tile(np.diag([1.0, 2.0]), (n, 1, 1))
    nis_all, nees_all = [], []
    for _ in range(steps):
        truth = truth @ F.T + rng.multivariate_normal(np.zeros(2), Q, n)
        z = truth[:, :1] + rng.normal(0, 0.5, (n, 1))
        x, P = kf_predict(x, P, F, np.tile(Q, (n, 1, 1)))
        x1, P1 = x[:1].copy(), P[:1].copy()
        r = kf_update(x, P, z, H, np.tile(R, (n, 1, 1)))
        x, P, nis = r.x, r.P, r.nis
        assert all(st == "ok" for st in r.status)
        # the batch result equals filtering the first track alone
        xs, Ps = kf_update(x1, P1, z[:1], H, R[None])[:2]
        np.testing.assert_allclose(x[:1], xs, atol=1e-12)
        np.testing.assert_allclose(P[:1], Ps, atol=1e-12)
        e = truth - x
        nees_all.append(np.einsum("ni,nij,nj->n", e, np.linalg.inv(P), e))
        nis_all.append(nis)
    nees = np.concatenate(nees_all[10:])
    nis = np.concatenate(nis_all[10:])
    assert stats.chi2.ppf(0.001, 2 * len(nees)) < nees.sum() < stats.chi2.ppf(0.999, 2 * len(nees))
    assert stats.chi2.ppf(0.001, len(nis)) < nis.sum() < stats.chi2.ppf(0.999, len(nis))
    assert np.allclose(P, np.swapaxes(P, 1, 2)) and np.all(np.linalg.eigvalsh(P) > 0)


def test_batched_update_skips_nonfinite_rows_like_the_single_form() -> None:
    """A NaN measurement leaves that filter's prior untouched; the others update."""
    from robopercept.core import Status
    from robopercept.filters import ekf_update

    H, R = np.array([[1.0, 0.0]]), np.array([[0.25]])
    x = np.array([[0.0, 1.0], [2.0, -1.0]])
    P = np.tile(np.diag([1.0, 2.0]), (2, 1, 1))
    z = np.array([[0.5], [np.nan]])
    r = kf_update(x, P, z, H, np.tile(R, (2, 1, 1)))
    assert list(r.status) == [Status.OK, Status.SKIPPED_NONFINITE]
    np.testing.assert_array_equal(r.x[1], x[1])
    np.testing.assert_array_equal(r.P[1], P[1])
    assert np.isnan(r.nis[1]) and np.isfinite(r.nis[0])
    single = ekf_update(x[0], P[0], z[0], H @ x[0], H, R)
    np.testing.assert_allclose(r.x[0], single.x, atol=1e-12)
    np.testing.assert_allclose(r.S[0], single.S, atol=1e-12)
    assert abs(r.nis[0] - single.nis) < 1e-12 and single.status == r.status[0]
