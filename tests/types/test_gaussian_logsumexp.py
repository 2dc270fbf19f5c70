"""Our logsumexp equals scipy's, edge cases included."""

import numpy as np
from scipy.special import logsumexp as scipy_lse

from robopercept.types.gaussian import logsumexp


def test_logsumexp_equals_scipy() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 2, 17, 500, 5000):
        a = rng.normal(0, 30, n)
        assert abs(logsumexp(a) - scipy_lse(a)) <= 1e-12 * max(1.0, abs(scipy_lse(a)))
    a = np.array([-np.inf, 0.0, -np.inf])
    assert logsumexp(a) == scipy_lse(a) == 0.0
    assert logsumexp(np.full(3, -np.inf)) == -np.inf == scipy_lse(np.full(3, -np.inf))
    assert logsumexp(np.array([1.0, np.inf])) == np.inf
    assert np.isnan(logsumexp(np.array([1.0, np.nan])))
    assert logsumexp(np.array([1000.0, 1000.0])) == 1000.0 + np.log(2.0)
