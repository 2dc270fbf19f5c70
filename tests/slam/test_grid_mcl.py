"""MCL on the occupancy map of the corrected Intel log, driven by the raw log's odometry and
scans, against the corrected poses of the same scans."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.errors import InvalidInputError
from robopercept.geometry.se2 import SE2
from robopercept.io.carmen import match_scans, read_carmen
from robopercept.mapping.occupancy import occupancy_grid
from robopercept.slam.grid_mcl import BeamModel, GridMcl, grid_mcl
from robopercept.slam.scan_matching import compose, relative
from robopercept.types import GridMap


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


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tracking(intel, seed) -> None:
    raw, cor, grid, idx = intel
    s0, n = int(idx[0]), 3000
    res = grid_mcl(raw.subset(slice(s0, s0 + n)), grid=grid, initial=cor.laser_poses[0], seed=seed)
    err, t, k = _errors(res, idx, cor, s0, n)
    # measured over the first 3000 scans (~10 min of log) at seeds 0 / 1 / 2: 0.055 / 0.084 /
    # 0.063 m RMS, worst 0.16 / 0.62 / 0.21 m; without beam skipping seeds 1 and 2 are lost
    # (5.7 / 11.2 m RMS) among the people and chairs the map does not hold
    assert np.sqrt(np.mean(err[t >= 10] ** 2)) <= 0.10 and err.max() < 1.0
    # NEES of the reported position covariance, reported (not a bound: the map's own error
    # and the time-correlated scans make MCL overconfident)
    d = res.poses[k, :2] - cor.laser_poses[(idx >= s0) & (idx < s0 + n), :2]
    cov = res.covariances[k, :2, :2] + 1e-6 * np.eye(2)
    nees = np.einsum("ni,nij,nj->n", d, np.linalg.inv(cov), d)
    assert np.isfinite(np.median(nees))
    assert res.particles.min() >= 1000


@pytest.mark.parametrize("rng_offset", [0, 20])
def test_global_localization_from_ten_start_points(intel, rng_offset) -> None:
    raw, cor, grid, idx = intel
    order = np.sort(raw.stamps)
    ok = 0
    for start in range(10):
        s0 = int(idx[0] + start * (idx[-1] - idx[0]) // 10)
        t0 = raw.stamps[s0]
        n = int(np.searchsorted(order, t0 + 90) - np.searchsorted(order, t0))
        res = grid_mcl(
            raw.subset(slice(s0, s0 + n)), grid=grid, initial=None, seed=start + rng_offset
        )
        err, t, _ = _errors(res, idx, cor, s0, n)
        late = err[t >= 60]
        ok += bool(late.size and np.all(late < 0.3))
    # measured 9 of 10 at rng offsets 0, 10, 20, 30 (uniform prior of 60000 particles that
    # first climb the first scan's likelihood field, KLD-sampling, augmented MCL, beam
    # skipping): the fourth start never converges — its 90 s are spent in the open lab among
    # desks and people the map does not hold. Without the climb and the beam skipping: 6-8.
    assert ok >= 9


def test_bad_arguments(intel) -> None:
    raw, _, grid, _ = intel
    with pytest.raises(InvalidInputError):
        grid_mcl(raw.subset(slice(0, 5)), grid=grid, initial=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(InvalidInputError):
        grid_mcl(raw.subset(slice(0, 5)), grid=grid, initial=np.zeros(3), n_particles=0)


def _box_room(w: float = 10.0, h: float = 8.0, res: float = 0.05) -> GridMap:
    """A walled rectangle: the border cells occupied, the rest free."""
    rows, cols = round(h / res), round(w / res)
    lo = np.full((rows, cols), -3.0)
    lo[[0, -1], :] = lo[:, [0, -1]] = 3.0
    return GridMap(SE2(), res, log_odds=lo)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_beam_model_ray_casting_against_the_exact_distance_to_the_walls(seed) -> None:
    grid = _box_room()
    rng = np.random.default_rng(seed)
    states = np.column_stack(
        [rng.uniform(0.5, 9.5, 200), rng.uniform(0.5, 7.5, 200), rng.uniform(-np.pi, np.pi, 200)]
    )
    angles = np.linspace(-np.pi / 2, np.pi / 2, 31)
    z = BeamModel(grid, max_range=30.0).expected_ranges(states, angles)
    # exact: distance to the inner faces of the border cells (x, y in [res, size - res])
    phi = states[:, 2, None] + angles
    c, s = np.cos(phi), np.sin(phi)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (10 - 0.05 - states[:, 0, None]) / c, (0.05 - states[:, 0, None]) / c)
        ty = np.where(s > 0, (8 - 0.05 - states[:, 1, None]) / s, (0.05 - states[:, 1, None]) / s)
    exact = np.minimum(np.abs(tx), np.abs(ty))
    err = z - exact
    # measured over 3 seeds: 0 .. +0.025 m (half a cell, the march's last step), mean 0.0125
    assert np.all(err > -0.005) and np.all(err < 0.03), (err.min(), err.max())
    assert np.mean(np.abs(err)) < 0.02


def test_beam_model_likelihood_peaks_at_the_true_pose() -> None:
    grid = _box_room()
    model = BeamModel(grid, max_range=30.0)
    angles = np.linspace(-np.pi / 2, np.pi / 2, 31)
    true = np.array([[3.0, 2.5, 0.4]])
    z = model.expected_ranges(true, angles)[0]
    z[::7] = np.inf  # no-return readings count as max-range ones
    shifted = true + np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, -0.2, 0.0], [0, 0, 0.1]])
    ll, used = model.loglik(shifted, z, angles)
    assert used == 31 and int(np.argmax(ll)) == 0
    with pytest.raises(InvalidInputError):
        BeamModel(grid, weights=(0.5, 0.5, 0.5, 0.5))


@pytest.mark.parametrize("seed", [0, 1])
def test_online_filter_tracks_the_intel_log_step_by_step(intel, seed) -> None:
    """GridMcl (the control-loop form): each scan's odometry increment fed as it comes, an
    update after every 5 cm / 0.05 rad; scored like grid_mcl's tracking test."""
    raw, cor, grid, idx = intel
    s0, n = int(idx[0]), 2000
    f = GridMcl(grid, initial=cor.laser_poses[0], max_range=30.0, n_particles=1000, seed=seed)
    est = np.zeros((n, 3))
    est[0] = f.estimate()[0]
    for i in range(1, n):
        f.predict(relative(raw.odom_poses[s0 + i - 1], raw.odom_poses[s0 + i]))
        if f.moved > 0.05:
            f.update(raw.ranges[s0 + i], raw.angles)
        est[i] = f.estimate()[0]
    m = (idx >= s0) & (idx < s0 + n)
    err = np.hypot(*(est[idx[m] - s0, :2] - cor.laser_poses[m, :2]).T)
    t = raw.stamps[idx[m]] - raw.stamps[s0]
    assert np.sqrt(np.mean(err[t >= 10] ** 2)) <= 0.10 and err.max() < 1.0
    assert f.updates > 300
    # tiny increments accumulate exactly: ten 1 cm / 0.01 rad steps are one composed motion
    g = GridMcl(grid, initial=cor.laser_poses[0], max_range=30.0, seed=0)
    total = np.zeros(3)
    for _ in range(10):
        g.predict([0.01, 0.0, 0.01])
        total = compose(total, np.array([0.01, 0.0, 0.01]))
    assert np.allclose(g.pending, total) and g.moved == pytest.approx(np.hypot(*total[:2]) + 0.1)
    with pytest.raises(InvalidInputError, match="initial"):
        GridMcl(grid, initial=[0.0, np.nan, 0.0], max_range=30.0)
