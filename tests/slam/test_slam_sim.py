"""SLAM and localization on simulated runs with known truth: consistency (NEES), FastSLAM vs
EKF-SLAM, unknown association, and handling of bad sightings and gaps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from robopercept.errors import InvalidInputError
from robopercept.eval.association import association_scores
from robopercept.eval.trajectory import absolute_trajectory_error, landmark_rmse, nees
from robopercept.io.datasets.simulated import slamlog_from_simulated
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.pipelines.slam import slam_metrics
from robopercept.sim.run import SimConfig, simulate
from robopercept.slam import ekf_localization, ekf_slam, fastslam, run_slam
from robopercept.slam.run import default_models

CFG = SimConfig(image_every=0, pinhole=False)


@pytest.fixture(scope="module")
def office(tmp_path_factory: pytest.TempPathFactory) -> SlamLog:
    d = tmp_path_factory.mktemp("office")
    simulate("office", d, steps=1200, seed=3, config=CFG)
    return slamlog_from_simulated(d)


def test_ekf_localization_is_consistent_monte_carlo(tmp_path: Path) -> None:
    """Bar-Shalom's test: the NEES averaged over R independent runs, per step, lies in the
    chi-square(3R)/R 95 % interval; its time average lies inside that interval too."""
    R, T = 8, 400
    runs = []
    for s in range(R):
        simulate("office", tmp_path / str(s), steps=T, seed=100 + s, config=CFG)
        log = slamlog_from_simulated(tmp_path / str(s))
        motion, sensor, _ = default_models(log)
        res = ekf_localization(log, motion=motion, sensor=sensor)
        e = res.trajectory.poses - log.truth.poses
        e[:, 2] = np.angle(np.exp(1j * e[:, 2]))
        runs.append(nees(e, res.trajectory.cov))
    avg = np.mean(runs, axis=0)[20:]  # after the initial transient
    lo, hi = chi2.ppf([0.025, 0.975], 3 * R) / R
    inside = np.mean((avg >= lo) & (avg <= hi))
    assert lo <= avg.mean() <= hi, (avg.mean(), lo, hi)
    assert inside >= 0.85


def test_fastslam_within_2x_of_ekf_slam_and_maps_every_landmark(office: SlamLog) -> None:
    ek = run_slam(office, method="ekf-slam")
    a_ek = absolute_trajectory_error(ek.trajectory, office.truth, "rigid").rmse
    for method in ("fastslam1", "fastslam2"):
        fs = run_slam(office, method=method, n_particles=100)
        a = absolute_trajectory_error(fs.trajectory, office.truth, "rigid").rmse
        assert a <= 2.0 * a_ek + 0.01, (method, a, a_ek)
        r, k, _ = landmark_rmse(fs.landmarks, office.landmarks)
        assert k == len(np.unique(office.meas_id)) and r < 0.1
    assert a_ek < 0.1
    r, _, _ = landmark_rmse(ek.landmarks, office.landmarks)
    assert r < 0.05
    # EKF-SLAM keeps the full covariance symmetric positive definite
    assert ek.counters["final_cov_repaired"] == 0


def test_least_squares_smoothing_beats_the_filters(office: SlamLog) -> None:
    """Batch smoothing from dead reckoning: better than EKF-SLAM (a filter) on the same log,
    converged, and the landmark covariances cover the map error."""
    from robopercept.slam import least_squares_slam

    motion, sensor, _ = default_models(office)
    ls = least_squares_slam(office, motion=motion, sensor=sensor)
    ek = run_slam(office, method="ekf-slam")
    a_ls = absolute_trajectory_error(ls.trajectory, office.truth, "rigid").rmse
    a_ek = absolute_trajectory_error(ek.trajectory, office.truth, "rigid").rmse
    assert a_ls < 0.05 and a_ls < a_ek, (a_ls, a_ek)
    r, k, _ = landmark_rmse(ls.landmarks, office.landmarks)
    assert k == len(np.unique(office.meas_id)) and r < 0.05
    assert ls.counters["iterations"] < 50
    assert np.all(np.linalg.eigvalsh(ls.landmarks.cov) > 0)
    # initialised from a filter it reaches the same optimum
    ls2 = least_squares_slam(office, motion=motion, sensor=sensor, init=ek)
    assert ls2.meta["cost"] == pytest.approx(ls.meta["cost"], rel=1e-6)


def test_least_squares_rejects_a_wrong_init(office: SlamLog) -> None:
    from robopercept.slam import least_squares_slam
    from robopercept.types import Trajectory

    bad = Trajectory(office.stamp[:10], office.truth.poses[:10])
    with pytest.raises(InvalidInputError, match="init"):
        least_squares_slam(office, init=bad)


def test_fastslam2_unknown_association_on_simulation(office: SlamLog) -> None:
    fs = run_slam(
        office, method="fastslam2", n_particles=50, known_association=False, init_sightings=1
    )
    a = absolute_trajectory_error(fs.trajectory, office.truth, "rigid").rmse
    assert a < 0.1
    assert len(fs.landmarks) == len(np.unique(office.meas_id))  # no duplicates, none missed
    sc = association_scores(fs.meta["association"], office.meas_id)
    assert sc.purity > 0.99 and sc.completeness > 0.99 and sc.split == sc.merged == 0, sc
    # the report names mapped landmarks by their sightings' true ids and scores the map
    m = slam_metrics(office, fs)
    assert m["association_purity"] == sc.purity and m["landmarks_matched"] == sc.n_true
    assert m["landmark_rmse_m"] < 0.1


def test_ekf_slam_nearest_neighbour_association_on_simulation(office: SlamLog) -> None:
    ek = run_slam(office, method="ekf-slam", known_association=False)
    known = run_slam(office, method="ekf-slam")
    a = absolute_trajectory_error(ek.trajectory, office.truth, "rigid").rmse
    a_known = absolute_trajectory_error(known.trajectory, office.truth, "rigid").rmse
    assert a < 1.2 * a_known + 0.005, (a, a_known)
    sc = association_scores(ek.meta["association"], office.meas_id)
    assert sc.purity > 0.99 and sc.completeness > 0.99 and sc.split == sc.merged == 0, sc
    assert len(ek.landmarks) == len(np.unique(office.meas_id))
    with pytest.raises(InvalidInputError, match="range-bearing"):
        ekf_slam(office, known_association=False, bearing_only=True)


def test_mcl_localizes(office: SlamLog) -> None:
    res = run_slam(office, method="mcl", n_particles=500)
    assert absolute_trajectory_error(res.trajectory, office.truth).rmse < 0.1
    assert absolute_trajectory_error(office.dead_reckoning(), office.truth).rmse > 0.5
    # the final particle cloud is returned, and its weighted mean is the last estimate
    ps = res.particles
    assert ps is not None and ps.states.shape == (500, 3) and res.status == "ok"
    w = ps.weights
    np.testing.assert_allclose(w @ ps.states[:, :2], res.trajectory.poses[-1, :2], atol=1e-9)


def _corrupt(log: SlamLog) -> SlamLog:
    z = log.meas_z.copy()
    ids = log.meas_id.copy()
    z[::17, 0] = np.nan
    z[5::23, 1] = np.inf
    ids[3::29] = 999  # not in the map
    stamp = log.stamp.copy()
    stamp[600:] += 30.0  # one huge time gap
    return SlamLog(
        log.name,
        stamp,
        log.odometry,
        log.meas_step,
        ids,
        z,
        log.start,
        log.truth,
        log.landmarks,
        meta=log.meta,
    )


def test_bad_sightings_and_gaps_are_counted_not_fatal(office: SlamLog) -> None:
    bad = _corrupt(office)
    n_nan = int((~np.isfinite(bad.meas_z).all(axis=1)).sum())
    for method in ("ekf-loc", "ekf-slam", "fastslam2", "mcl"):
        res = run_slam(bad, method=method, n_particles=100)
        assert res.counters["nonfinite_measurements"] == n_nan
        assert res.counters["large_time_gaps"] == 1
        assert np.all(np.isfinite(res.trajectory.poses))
    res = run_slam(bad, method="ekf-loc")
    assert res.counters["unknown_landmark_ids"] == int(np.sum(bad.meas_id == 999))


def test_fastslam_rejects_gross_outliers_and_survives_zero_likelihood(office: SlamLog) -> None:
    z = office.meas_z.copy()
    bad = office.meas_step == 300
    z[bad, 0] = 1e6  # sightings no particle can explain
    log = SlamLog(
        office.name,
        office.stamp,
        office.odometry,
        office.meas_step,
        office.meas_id,
        z,
        office.start,
        office.truth,
        office.landmarks,
        meta=office.meta,
    )
    motion, sensor, _ = default_models(log)
    res = fastslam(log, version=2, n_particles=50, motion=motion, sensor=sensor)
    assert res.counters["gated"] >= 50 * int(bad.sum())
    assert absolute_trajectory_error(res.trajectory, office.truth, "rigid").rmse < 0.1
    # an update in which every particle has zero likelihood leaves the weights alone
    from robopercept.slam.fastslam import FastSlam

    fs = FastSlam(np.zeros(3), 20, 2, motion, sensor, np.random.default_rng(0))
    fs.lw = np.log(np.linspace(1, 2, 20) / np.linspace(1, 2, 20).sum())
    before = fs.lw.copy()
    fs._reweight(np.full(20, -np.inf))
    assert np.array_equal(fs.lw, before) and fs.counters["all_zero_likelihood"] == 1
    fs._reweight(np.r_[np.full(19, -np.inf), np.nan])
    assert fs.counters["all_zero_likelihood"] == 2 and np.all(np.isfinite(fs.lw))


def test_run_slam_rejects_unknown_methods(office: SlamLog) -> None:
    with pytest.raises(InvalidInputError, match="method: expected one of"):
        run_slam(office, method="graph-slam")
    with pytest.raises(InvalidInputError, match="init must be a SlamResult"):
        run_slam(office, method="least-squares", known_association=False, init=office.truth)


def test_least_squares_with_unknown_association_on_simulation(office: SlamLog) -> None:
    """FastSLAM 2.0's association, loop closure and robust smoothing: as accurate as the
    known-association smoother, no landmark merged wrongly or mapped twice."""
    ls = run_slam(
        office, method="least-squares", n_particles=50, known_association=False, init_sightings=1
    )
    known = run_slam(office, method="least-squares", n_particles=50)
    ate = absolute_trajectory_error(ls.trajectory, office.truth, "rigid").rmse
    ate_k = absolute_trajectory_error(known.trajectory, office.truth, "rigid").rmse
    assert ate < 1.2 * ate_k + 0.005, (ate, ate_k)
    sc = association_scores(ls.meta["association"], office.meas_id)
    assert sc.purity == 1.0 and sc.completeness == 1.0, sc


def test_bearing_only_ekf_slam_with_delayed_initialisation(office: SlamLog) -> None:
    """Ranges ignored; landmarks start once their rays intersect with depth sd <= 10 % of range.
    Weak (see docs): it halves the dead-reckoning error but is far from range-bearing SLAM."""
    motion, sensor, _ = default_models(office)
    res = ekf_slam(office, motion=motion, sensor=sensor, bearing_only=True)
    dr = absolute_trajectory_error(office.dead_reckoning(), office.truth).rmse
    a = absolute_trajectory_error(res.trajectory, office.truth, "rigid").rmse
    assert res.counters["landmarks_initialised"] == len(np.unique(office.meas_id))
    assert a < 0.7 * dr, (a, dr)
    assert res.counters["final_cov_repaired"] == 0


def test_particle_count_is_capped_and_checked():
    """Reliability caps: 1e8 particles ran into a MemoryError deep in numpy (the CLI had a
    cap, the API did not)."""
    from robopercept.errors import InvalidInputError
    from robopercept.slam import run_slam

    for n, pat in ((0, r"1\.\.1000000"), (10**8, r"1\.\.1000000"), (2.5, "an integer")):
        with pytest.raises(InvalidInputError, match=pat):
            run_slam(None, n_particles=n)  # type: ignore[arg-type]
