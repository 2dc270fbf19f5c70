"""Particle filter: resampling schemes are unbiased, all-zero likelihoods are survived."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.errors import InvalidInputError
from robopercept.filters import ParticleFilter, effective_sample_size, pf_update, resample, roughen


@pytest.mark.parametrize("method", ["systematic", "stratified", "residual", "multinomial"])
def test_resampling_reproduces_the_weights(method: str) -> None:
    rng = np.random.default_rng(0)
    w = rng.random(50) ** 3
    w /= w.sum()
    counts = np.zeros(50)
    for _ in range(400):
        counts += np.bincount(resample(np.log(w), rng, method), minlength=50)
    freq = counts / counts.sum()
    assert np.max(np.abs(freq - w)) < 0.01
    if method in ("systematic", "residual"):  # low variance: floor(M w) copies guaranteed
        idx = resample(np.log(w), rng, method)
        c = np.bincount(idx, minlength=50)
        assert np.all(c >= np.floor(50 * w)) and np.all(
            c <= np.ceil(50 * w) + (method == "residual") * 50
        )


def test_unknown_method_and_empty_states_raise() -> None:
    with pytest.raises(InvalidInputError, match="method"):
        resample(np.zeros(3), np.random.default_rng(0), "bogus")
    with pytest.raises(InvalidInputError, match=r"\(M, D\)"):
        ParticleFilter(np.zeros((0, 2)), np.random.default_rng(0))


def test_all_zero_likelihood_is_reported_and_weights_survive() -> None:
    lw = np.log(np.array([0.1, 0.2, 0.7]))
    new, st = pf_update(lw, np.full(3, -np.inf))
    assert st == "all_zero_likelihood" and np.array_equal(new, lw)
    new, st = pf_update(lw, np.array([np.nan, 0.0, -np.inf]))
    assert st == "ok" and np.allclose(np.exp(new), [0, 1, 0])
    assert effective_sample_size(np.full(4, -np.inf)) == pytest.approx(4.0)


def test_particle_filter_tracks_a_random_walk_and_recovers_from_zero_likelihood() -> None:
    rng = np.random.default_rng(1)
    pf = ParticleFilter(rng.normal(size=(2000, 1)), rng, roughening=0.1)
    x, errs = 0.0, []
    for k in range(200):
        x += rng.normal() * 0.1
        pf.predict(lambda s, g: s + g.normal(size=s.shape) * 0.1)
        z = x + rng.normal() * 0.2
        if k == 100:  # a measurement nobody can explain
            st = pf.update(lambda s: np.full(len(s), -np.inf))
            assert st == "all_zero_likelihood"
        else:
            pf.update(lambda s, z=z: -0.5 * ((z - s[:, 0]) / 0.2) ** 2)
        est = pf.weights @ pf.states[:, 0]
        assert np.isfinite(est)
        errs.append(est - x)
    assert np.sqrt(np.mean(np.square(errs[20:]))) < 0.17  # the optimal (Kalman) error is 0.125
    assert pf.status["resampled"] > 0 and pf.status["all_zero_likelihood"] == 1


def test_roughening_spreads_copies() -> None:
    rng = np.random.default_rng(0)
    s = np.repeat(np.array([[0.0, 0.0], [1.0, 2.0]]), 50, axis=0)
    r = roughen(s, rng, 0.2)
    assert len(np.unique(r[:, 0])) == 100
    assert np.std(r[:50, 1]) == pytest.approx(0.2 * 2 * 100**-0.5, rel=0.3)


def test_log_likelihoods_of_the_wrong_shape_are_named() -> None:
    """Reliability D30: a log-likelihood of the wrong shape was a raw numpy ValueError."""
    from robopercept.errors import ShapeError

    pf = ParticleFilter(np.zeros((10, 2)), np.random.default_rng(0))
    with pytest.raises(
        ShapeError, match=r"expected one per particle, shape \(10,\), got \(10, 1\)"
    ):
        pf.update(lambda x: np.zeros((10, 1)))
    assert str(pf.update(lambda x: np.zeros(10))) and pf.update(lambda x: 0.0) is not None


def test_infinite_likelihoods_share_the_weight() -> None:
    """A +inf log-likelihood gave NaN weights with status ok (found writing docs/reliability)."""
    lw = np.full(4, -np.log(4))
    out, st = pf_update(lw, np.array([np.inf, np.inf, 0.0, -np.inf]))
    assert str(st) and np.allclose(np.exp(out), [0.5, 0.5, 0.0, 0.0])
