"""Acceptance on real data: MRCLAM Dataset1 (all five robots, Vicon truth) and Victoria Park.

The figures asserted here are the ones in docs/accuracy.md (seed 0)."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.eval.trajectory import absolute_trajectory_error, landmark_rmse
from robopercept.io.datasets.mrclam import load_mrclam
from robopercept.io.datasets.victoria_park import load_victoria_park
from robopercept.pipelines.slam import gps_rms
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
    ekf = absolute_trajectory_error(run_slam(log, "ekf-loc").trajectory, log.truth).rmse
    assert ekf <= (0.15 if robot == 1 else 0.20), ekf
    mcl = absolute_trajectory_error(
        run_slam(log, "mcl", n_particles=500).trajectory, log.truth
    ).rmse
    assert mcl <= 0.20, mcl


@pytest.mark.parametrize("robot", ROBOTS)
def test_slam_known_correspondences(logs, robot: int) -> None:
    log = logs[robot]
    bound = 0.30 if robot == 1 else 0.40
    for method, n in (("ekf-slam", 1), ("fastslam2", 300), ("fastslam1", 300)):
        res = run_slam(log, method, n_particles=n)
        ate = absolute_trajectory_error(res.trajectory, log.truth, "rigid").rmse
        lm, k, _ = landmark_rmse(res.landmarks, log.landmarks)
        assert k == 15, (method, k)
        assert ate <= bound, (method, ate)
        assert lm <= 0.15, (method, lm)
        if res.trajectory.cov is not None:
            assert np.all(np.linalg.eigvalsh(res.trajectory.cov) > 0)
        if method == "ekf-slam":
            assert res.counters["final_cov_repaired"] == 0
        else:  # the map covariances are positive definite too (the seed's FastSLAM's were not)
            assert np.all(np.linalg.eigvalsh(res.landmarks.cov) > 0)


def test_victoria_park_fastslam2_whole_log() -> None:
    log = load_victoria_park(need_dataset("victoria_park"))
    res = run_slam(log, "fastslam2", n_particles=50, seed=0)
    assert np.all(np.isfinite(res.trajectory.poses))
    assert len(res.landmarks) == 151
    assert np.all(np.linalg.eigvalsh(res.landmarks.cov) > 0)
    rms, med, _, _ = gps_rms(res.trajectory, log.gps)
    dr, _, _, _ = gps_rms(log.dead_reckoning(), log.gps)
    assert dr > 80.0  # dead reckoning is ~92 m RMS from GPS
    assert rms < 12.0 and med < 8.0, (rms, med)  # seed 0 reaches 8.1 m RMS, 6.6 m median
