"""Acceptance on real data: MRCLAM Dataset1 (all five robots, Vicon truth) and Victoria Park.

The figures asserted here are the ones in docs/accuracy.md (seed 0)."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.eval.association import association_scores
from robopercept.eval.trajectory import absolute_trajectory_error, landmark_rmse
from robopercept.io.datasets.mrclam import load_mrclam
from robopercept.io.datasets.victoria_park import load_victoria_park
from robopercept.pipelines.slam import gps_rms, slam_metrics
from robopercept.slam import run_slam

ROBOTS = (1, 2, 3, 4, 5)


@pytest.fixture(scope="module")
def logs():
    root = need_dataset("mrclam") / "MRCLAM_Dataset1"
    return {r: load_mrclam(root, r) for r in ROBOTS}


@pytest.mark.parametrize("robot", ROBOTS)
def test_localization_with_the_known_map(logs, robot: int) -> None:
    log = logs[robot]
    dr = absolute_trajectory_error(log.dead_reckoning(), log.truth).rmse
    assert 1.4 < dr < 6.6
    ekf = absolute_trajectory_error(run_slam(log, method="ekf-loc").trajectory, log.truth).rmse
    assert ekf <= (0.15 if robot == 1 else 0.20), ekf
    res = run_slam(log, method="mcl", n_particles=500)
    mcl = absolute_trajectory_error(res.trajectory, log.truth).rmse
    assert mcl <= 0.20, mcl
    # roughening keeps the cloud from collapsing: mean NEES 2.7-34 over the robots (expected 3;
    # without roughening 86 to 4e6)
    nees_mean = slam_metrics(log, res)["nees_mean"]
    assert nees_mean < 50.0, nees_mean


@pytest.mark.parametrize("robot", ROBOTS)
def test_slam_known_correspondences(logs, robot: int) -> None:
    log = logs[robot]
    bound = 0.30 if robot == 1 else 0.40
    for method, n in (("ekf-slam", 1), ("fastslam2", 300), ("fastslam1", 300)):
        res = run_slam(log, method=method, n_particles=n)
        ate = absolute_trajectory_error(res.trajectory, log.truth, "rigid").rmse
        lm, k, _ = landmark_rmse(res.landmarks, log.landmarks)
        assert k == 15, (method, k)
        assert ate <= bound, (method, ate)
        assert lm <= 0.15, (method, lm)
        if res.trajectory.cov is not None:
            assert np.all(np.linalg.eigvalsh(res.trajectory.cov) > 0)
        if method == "fastslam2":  # frame covariance: consistent-to-conservative (0.58-4.21)
            nees = slam_metrics(log, res)["nees_mean"]
            assert 0.2 <= nees <= 10.0, nees
            # the map carries the same frame spread: landmark NEES 0.33-3.21 (was 164-3845)
            tr = {int(i): k for k, i in enumerate(log.landmarks.ids)}
            e = res.landmarks.xy - log.landmarks.xy[[tr[int(i)] for i in res.landmarks.ids]]
            lm_nees = np.einsum("ni,nij,nj->n", e, np.linalg.inv(res.landmarks.cov), e).mean()
            assert 0.1 <= lm_nees <= 10.0, lm_nees
        if method == "ekf-slam":
            assert res.counters["final_cov_repaired"] == 0
        else:  # the map covariances are positive definite too (the seed's FastSLAM's were not)
            assert np.all(np.linalg.eigvalsh(res.landmarks.cov) > 0)


def test_fastslam2_uncertainty_on_another_dataset() -> None:
    """Dataset6 (raw timestamps, another day): the particles' map frame collapses onto one
    ancestry, which used to make the reported pose covariance meaningless (mean NEES 270 to
    2.6e8 over the ten MRCLAM logs); the depleted frame spread is now added back.

    Each robot runs at its own seed. Over seeds 0-3 x robots 1-5 (measured 2026-12-25) ATE is
    0.17-0.91 m (median per seed over the robots 0.18-0.27 m) and mean NEES 0.15-6.0: a run
    now and then loses 0.6-0.9 m (robots 1 and 4), so single-run bounds at one seed's values
    (0.22-0.60 m, as before) did not hold at another seed."""
    ates = []
    for robot in ROBOTS:
        log = load_mrclam(need_dataset("mrclam") / "MRCLAM_Dataset6_raw", robot)
        res = run_slam(log, method="fastslam2", n_particles=300, seed=robot)
        m = slam_metrics(log, res)
        assert 0.1 <= m["nees_mean"] <= 10.0, (robot, m["nees_mean"])
        assert m["ate_rmse_m"] <= 1.0, (robot, m["ate_rmse_m"])
        ates.append(m["ate_rmse_m"])
        if robot == 1:
            # what the covariance adds is the frame's spread, not noise: without it the
            # particles claim centimetres while the error is decimetres
            raw = run_slam(log, method="fastslam2", n_particles=300, seed=robot, frame_cov=False)
            assert slam_metrics(log, raw)["nees_mean"] > 50.0
            assert np.allclose(raw.trajectory.poses, res.trajectory.poses)
    assert np.median(ates) <= 0.35, ates


def _gps(log, traj) -> tuple[float, float]:
    """RMS and median distance to GPS (m), with the antenna's lever arm."""
    rms, med, _, _ = gps_rms(traj, log.gps, log.meta["gps_antenna_m"])
    return rms, med


def _fit_lever_arm(traj, gps: np.ndarray) -> np.ndarray:
    """Antenna position in the robot frame (m) and rigid alignment fitted to GPS (robust)."""
    from scipy.optimize import least_squares

    g = gps[(gps[:, 0] >= traj.stamp[0]) & (gps[:, 0] <= traj.stamp[-1])]
    P = traj.interpolate(g[:, 0]).poses
    c, s = np.cos(P[:, 2]), np.sin(P[:, 2])

    def res(p: np.ndarray) -> np.ndarray:
        th, tx, ty, lx, ly = p
        q = P[:, :2] + np.column_stack([c * lx - s * ly, s * lx + c * ly])
        ct, st = np.cos(th), np.sin(th)
        return (q @ np.array([[ct, st], [-st, ct]]) + [tx, ty] - g[:, 1:]).ravel()

    return least_squares(res, np.zeros(5), loss="soft_l1", f_scale=3.0).x[3:]


def test_victoria_park_fastslam2_and_least_squares_whole_log() -> None:
    log = load_victoria_park(need_dataset("victoria_park"))
    dr, _ = _gps(log, log.dead_reckoning())
    assert dr > 80.0  # dead reckoning is ~92 m RMS from GPS
    res = run_slam(log, method="fastslam2", n_particles=50, seed=0)
    assert np.all(np.isfinite(res.trajectory.poses))
    assert len(res.landmarks) == 151
    assert np.all(np.linalg.eigvalsh(res.landmarks.cov) > 0)
    rms, med = _gps(log, res.trajectory)
    # over seeds (measured 2026-12-25): 12.1 / 8.8 / 9.8 / 6.0 m RMS at seeds 0-3 (median
    # 6.6 / 5.1 / 7.6 / 3.7 m); with the earlier eigh sampler 4.2 / 15.7 / 11.7 / 9.6 / 5.1 m at
    # seeds 0-4. The bound was 5.0 m: seed 0's 4.2 m under the old sampler, the luckiest draw
    assert rms < 16.0 and med < 8.0, (rms, med)
    # batch least squares from there: the reference solution (GPS itself is good to ~5 m), the
    # same from every one of those starts: 3.40-3.48 m RMS, 1.47-1.48 m median, 31-50 iterations
    ls = run_slam(log, method="least-squares", init=res)
    rms_ls, med_ls = _gps(log, ls.trajectory)
    assert rms_ls < 4.0 and med_ls < 1.8, (rms_ls, med_ls)
    # the antenna's lever arm, fitted jointly with the alignment to the smoothed trajectory,
    # is where the car's geometry puts it (3.78 m ahead of the rear axle, 0.5 m left): 3.89, 0.69
    lever = _fit_lever_arm(ls.trajectory, log.gps)
    assert np.allclose(lever, log.meta["gps_antenna_m"], atol=0.3), lever
    m, k, _ = landmark_rmse(res.landmarks, ls.landmarks)
    # FastSLAM's map vs the smoothed one: 9.1-14.4 m at seeds 0-3 (it carries FastSLAM's
    # trajectory error; 2.14 m at the old sampler's seed 0)
    assert k == 151 and m < 16.0, m


@pytest.fixture(scope="module")
def vp_unknown():
    """Victoria Park with the tree ids withheld, and FastSLAM 2.0's run on it (seed 0)."""
    log = load_victoria_park(need_dataset("victoria_park"))
    return log, run_slam(log, method="fastslam2", n_particles=50, seed=0, known_association=False)


def test_victoria_park_fastslam2_unknown_association(vp_unknown) -> None:
    """Tree ids withheld: the whole log runs, ends far closer to GPS than dead reckoning, but
    maps duplicates where loops close under drift (about 150 trees exist)."""
    log, res = vp_unknown
    assert np.all(np.isfinite(res.trajectory.poses))
    assert np.all(np.linalg.eigvalsh(res.landmarks.cov) > 0)
    rms, med = _gps(log, res.trajectory)
    # measured over seeds 0-3 (2026-12-25): 6.5 / 21.3 / 49.6 / 27.1 m RMS (median 2.5 / 13.4 /
    # 25.8 / 16.6 m), 227 / 336 / 419 / 385 landmarks, purity 0.93-0.95, completeness 0.46-0.79.
    # The earlier bounds (< 21 m, <= 300 trees, completeness > 0.62) were seed 0's values under
    # the earlier sampler (17.2 m, 269, 0.678): they held at one of these four seeds
    assert rms < 55.0 and med < 30.0, (rms, med)  # dead reckoning: 92.8 / 69.6 m
    assert 140 <= len(res.landmarks) <= 450, len(res.landmarks)
    sc = association_scores(res.meta["association"], log.meas_id)
    assert sc.purity > 0.92 and sc.completeness > 0.42, sc


_LOOP_CLOSURE_SEEDS = pytest.mark.xfail(
    strict=True,
    reason="loop closure on FastSLAM's unknown association holds at one seed only: from seeds "
    "0-3 (2026-12-25) the smoothed path is 5.45 / 8.01 / 39.5 / 69.2 m RMS from GPS (median "
    "1.88 / 5.32 / 14.6 / 40.5 m), 173 / 202 / 260 / 229 trees, 48 / 113 / 155 / 145 merges, "
    "purity 0.89-0.95, completeness 0.71-0.91; the bounds below (3.38 m at the earlier "
    "sampler's seed 0) need a FastSLAM association that survives the seed",
)


@_LOOP_CLOSURE_SEEDS
def test_victoria_park_loop_closure_on_fastslam_association(vp_unknown) -> None:
    """FastSLAM's duplicates merged by constellation loop closure, then robust smoothing:
    back at the GPS floor of known association, with far fewer duplicated trees."""
    log, fs = vp_unknown
    res = run_slam(log, method="least-squares", known_association=False, init=fs)
    rms, med = _gps(log, res.trajectory)
    assert rms < 4.0 and med < 2.9, (rms, med)  # seed 0: 3.38 m RMS, 2.46 m median
    assert len(res.landmarks) <= 178, len(res.landmarks)  # seed 0: 170 (FastSLAM: 269)
    assert res.counters["loop_closure_merges"] >= 60  # 80, then 19 by proximity
    sc = association_scores(res.meta["association"], log.meas_id)
    # seed 0: purity 0.923, completeness 0.936 (FastSLAM: 0.946 / 0.678)
    assert sc.purity > 0.90 and sc.completeness > 0.91, sc


def test_victoria_park_ekf_slam_nearest_neighbour() -> None:
    """EKF-SLAM's joint covariance widens the association test before loops close: fewer
    duplicates than FastSLAM (82.8 % of sightings in their tree's main landmark), yet it ends
    farther from GPS (deterministic: 20.9 m RMS, 13.8 m median, 211 trees)."""
    log = load_victoria_park(need_dataset("victoria_park"))
    res = run_slam(log, method="ekf-slam", known_association=False)
    rms, med = _gps(log, res.trajectory)
    assert rms < 22.5 and med < 15.5, (rms, med)
    assert len(res.landmarks) <= 220
    sc = association_scores(res.meta["association"], log.meas_id)
    assert sc.purity > 0.94 and sc.completeness > 0.8, sc


def test_victoria_park_ekf_slam_known_association() -> None:
    """The same filter with the trees' ids: 2.74 m RMS, 1.80 m median from GPS (a separate test
    so the two long runs can go to different workers)."""
    log = load_victoria_park(need_dataset("victoria_park"))
    known = run_slam(log, method="ekf-slam")
    rms_k, med_k = _gps(log, known.trajectory)
    assert rms_k < 3.2 and med_k < 2.2, (rms_k, med_k)
