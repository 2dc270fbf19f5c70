"""The compiled FastSLAM range-bearing kernels against the numpy path they replace."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from robopercept.core.jit import use_numba
from robopercept.io.datasets.simulated import slamlog_from_simulated
from robopercept.sim.run import SimConfig, simulate
from robopercept.slam import OdometryMotionModel, RangeBearingModel, fastslam
from robopercept.slam.run import default_models

pytestmark = pytest.mark.skipif(not use_numba(), reason="numba not installed ([fast] extra)")


@pytest.fixture(scope="module")
def office(tmp_path_factory):
    d = tmp_path_factory.mktemp("office")
    simulate("office", d, steps=300, seed=5, config=SimConfig(image_every=0, pinhole=False))
    return slamlog_from_simulated(d)


def _run(log, version, compiled, monkeypatch, seed):
    if not compiled:
        module = importlib.import_module("robopercept.slam.fastslam")
        monkeypatch.setattr(module, "_range_bearing_kernels", lambda: None)
    motion, sensor, _ = default_models(log)
    res = fastslam(
        log,
        version=version,
        n_particles=100,
        motion=motion,
        sensor=sensor,
        trajectory="filtered",
        seed=seed,
    )
    monkeypatch.undo()
    return res


@pytest.mark.parametrize("version", [1, 2])
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_fastslam_equals_the_numpy_path(office, version, seed, monkeypatch):
    """Same random stream, same algebra: the runs agree to round-off."""
    a = _run(office, version, True, monkeypatch, seed)
    b = _run(office, version, False, monkeypatch, seed)
    assert np.allclose(a.trajectory.poses, b.trajectory.poses, rtol=0, atol=1e-9)
    assert np.allclose(a.landmarks.xy, b.landmarks.xy, rtol=0, atol=1e-9)
    assert np.allclose(a.trajectory.cov, b.trajectory.cov, rtol=0, atol=1e-12)
    assert a.counters == b.counters


def test_kernels_equal_the_stacked_numpy_algebra():
    from robopercept.slam.fastslam import FastSlam, _range_bearing_kernels

    k = _range_bearing_kernels()
    rng = np.random.default_rng(4)
    M, C, K = 7, 6, 4
    sensor = RangeBearingModel(0.2, 0.03)
    fs = FastSlam(np.zeros(3), M, 2, OdometryMotionModel(), sensor, rng, capacity=C)
    X = rng.normal(0, 1, (M, 3))
    mu = rng.uniform(-8, 8, (M, C, 2))
    L = rng.normal(0, 0.3, (M, C, 2, 2))
    Sg = L @ np.swapaxes(L, -1, -2) + 0.01 * np.eye(2)
    A = rng.normal(0, 0.1, (M, 3, 3))
    P = A @ np.swapaxes(A, 1, 2) + 1e-3 * np.eye(3)
    Pc = np.diag([0.04, 0.02, 0.01])
    cols = np.array([5, 0, 3, 1])
    z = np.c_[rng.uniform(1, 9, K), rng.uniform(-np.pi, np.pi, K)]
    out = [np.empty((M, K, 2)), np.empty((M, K, 2, 3)), np.empty((M, K, 2, 2))]
    out += [np.empty((M, K)) for _ in range(3)]
    gate = 3.0
    k.gated_innovations(X, P, True, Pc, mu, Sg, cols, z, sensor.R, gate, *out)
    y, Hx, Qi, logdet, d2, ldt = out
    Xr = np.repeat(X, K, axis=0)
    yr, Hxr, _, Q, Qir, ldr = fs._innov(
        Xr, mu[:, cols].reshape(-1, 2), Sg[:, cols].reshape(-1, 2, 2), np.tile(z, (M, 1))
    )
    HxT = np.swapaxes(Hxr, 1, 2)
    Pown = np.repeat(P, K, axis=0)
    G = Hxr @ (Pown + Pc) @ HxT + Q
    d2r = np.einsum("ni,nij,nj->n", yr, np.linalg.inv(G), yr)
    ldtr = np.linalg.slogdet(Hxr @ Pown @ HxT + Q)[1]
    for got, ref in ((y, yr), (Hx, Hxr), (Qi, Qir), (logdet, ldr), (d2, d2r)):
        assert np.allclose(got.reshape(ref.shape), ref, rtol=1e-10, atol=1e-12)
    out_gate = d2.ravel() > gate  # log det of the own covariance: only where the gate rejects
    assert 0 < out_gate.sum() < len(out_gate)
    assert np.allclose(ldt.ravel()[out_gate], ldtr[out_gate], rtol=1e-10)
    # proposal sums over a mask
    inl = rng.random((M, K)) < 0.7
    Ak, bk, sk = np.empty((M, 3, 3)), np.empty((M, 3)), np.empty((M, 3))
    k.accumulate_proposal(y, Hx, Qi, logdet, inl, Ak, bk, sk)
    HtQi = np.swapaxes(Hx, -1, -2) @ Qi
    assert np.allclose(Ak, np.sum(np.where(inl[..., None, None], HtQi @ Hx, 0), axis=1))
    assert np.allclose(
        bk, np.sum(np.where(inl[..., None], np.einsum("mkij,mkj->mki", HtQi, y), 0), 1)
    )
    assert np.allclose(sk[:, 2], inl.sum(1)) and np.allclose(
        sk[:, 1], np.where(inl, logdet, 0).sum(1)
    )
    # landmark update in place, Joseph form
    rows, cc = np.repeat(np.arange(M), K), np.tile(cols, M)
    zz = np.tile(z, (M, 1))
    fs.X, fs.mu, fs.Sg, fs.landmark_var = X.copy(), mu.copy(), Sg.copy(), 1e-5
    ref_ll = fs._update_landmarks(rows, cc, zz)
    mu2, Sg2, ll = mu.copy(), Sg.copy(), np.empty(len(rows))
    k.update_landmarks(X, rows, cc, zz, mu2, Sg2, sensor.R, 1e-5, ll)
    assert np.allclose(mu2, fs.mu, rtol=0, atol=1e-12)
    assert np.allclose(Sg2, fs.Sg, rtol=0, atol=1e-14)
    assert np.allclose(ll, ref_ll, rtol=1e-12, atol=1e-12)
