"""MCL on the occupancy map of the corrected Intel log, driven by the raw log's odometry and
scans, against the corrected poses of the same scans."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.errors import InvalidInputError
from robopercept.io.carmen import match_scans, read_carmen
from robopercept.mapping.occupancy import occupancy_grid
from robopercept.slam.grid_mcl import grid_mcl


@pytest.fixture(scope="module")
def intel():
    d = need_dataset("laser_logs")
    raw = read_carmen(d / "intel-raw.log.gz")
    cor = read_carmen(d / "intel-corrected.log.gz")
    grid = occupancy_grid(cor.laser_poses, cor.ranges, cor.angles, max_range=cor.max_range)
    return raw, cor, grid, match_scans(cor, raw)


def _errors(res, idx, cor, s0, n):
    m = (idx >= s0) & (idx < s0 + n)
    k = idx[m] - s0
    err = np.hypot(*(res.poses[k, :2] - cor.laser_poses[m, :2]).T)
    return err, res.stamps[k] - res.stamps[0], k


def test_tracking(intel) -> None:
    raw, cor, grid, idx = intel
    s0, n = int(idx[0]), 3000
    res = grid_mcl(raw.subset(slice(s0, s0 + n)), grid, initial=cor.laser_poses[0], seed=0)
    err, t, k = _errors(res, idx, cor, s0, n)
    # measured 0.057 m RMS, worst 0.15 m over the first 3000 scans (~10 min of log)
    assert np.sqrt(np.mean(err[t >= 10] ** 2)) <= 0.10 and err.max() < 0.3
    # NEES of the reported position covariance, reported (not a bound: the map's own error
    # and the time-correlated scans make MCL overconfident)
    d = res.poses[k, :2] - cor.laser_poses[(idx >= s0) & (idx < s0 + n), :2]
    cov = res.covariances[k, :2, :2] + 1e-6 * np.eye(2)
    nees = np.einsum("ni,nij,nj->n", d, np.linalg.inv(cov), d)
    assert np.isfinite(np.median(nees))
    assert res.particles.min() >= 1000


def test_global_localization_from_ten_start_points(intel) -> None:
    raw, cor, grid, idx = intel
    order = np.sort(raw.stamps)
    ok = 0
    for seed in range(10):
        s0 = int(idx[0] + seed * (idx[-1] - idx[0]) // 10)
        t0 = raw.stamps[s0]
        n = int(np.searchsorted(order, t0 + 90) - np.searchsorted(order, t0))
        res = grid_mcl(raw.subset(slice(s0, s0 + n)), grid, initial=None, seed=seed)
        err, t, _ = _errors(res, idx, cor, s0, n)
        late = err[t >= 60]
        ok += bool(late.size and np.all(late < 0.3))
    # measured 8 of 10 (uniform prior, 60000 particles, KLD-sampling, augmented MCL): the start
    # at the log's beginning and the fourth start do not converge within 60 s
    assert ok >= 8


def test_bad_arguments(intel) -> None:
    raw, _, grid, _ = intel
    with pytest.raises(InvalidInputError):
        grid_mcl(raw.subset(slice(0, 5)), grid, initial=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(InvalidInputError):
        grid_mcl(raw.subset(slice(0, 5)), grid, initial=np.zeros(3), n_particles=0)
