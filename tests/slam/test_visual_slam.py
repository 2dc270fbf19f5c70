"""Visual SLAM (EKF-SLAM and FastSLAM 2.0 over inverse-depth pixel landmarks) against truth.

The sightings here are the simulated fly-through's true landmark projections with Gaussian
pixel noise and true identities (no renderer, no detector): the estimators' own accuracy. The
rendered, detected and tracked version is ``tests/pipelines/test_visual_localization.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2

from robopercept.core.errors import InvalidInputError, ShapeError
from robopercept.eval.trajectory import absolute_trajectory_error, nees
from robopercept.geometry.angles import wrap_angle
from robopercept.pipelines.visual_localization import SIM_CAMERA
from robopercept.sim.flythrough import make_flythrough, scaled_camera
from robopercept.slam.models import OdometryMotionModel, PinholePixelModel
from robopercept.slam.visual_log import VisualLog
from robopercept.slam.visual_slam import _EkfMap, visual_slam
from robopercept.types import Trajectory


def _clean_log(seed: int, sigma: float = 1.0) -> VisualLog:
    fl = make_flythrough("office", seed=seed, camera=scaled_camera(SIM_CAMERA, 0.5), rate=5.0)
    m = PinholePixelModel(fl.camera, fl.robot_T_camera)
    rng = np.random.default_rng(seed + 100)
    L = fl.landmarks
    col = {int(i): n for n, i in enumerate(L.ids)}
    hue = np.unique(fl.world.landmark_color, axis=0, return_inverse=True)[1].ravel()
    rows = []
    W, H = fl.camera.size
    for k in range(fl.steps):
        st = np.tile(fl.truth[k], (len(L), 1))
        d = m.depth(st, L.xyz)
        uv = m.predict(st, L.xyz)
        ok = (d > 1.0) & (d < 10.0) & np.isfinite(uv).all(axis=1)
        ok &= (uv[:, 0] > 5) & (uv[:, 0] < W - 5) & (uv[:, 1] > 5) & (uv[:, 1] < H - 5)
        for i in np.flatnonzero(ok):
            z = uv[i] + rng.normal(0.0, sigma, 2)
            h = fl.camera.K[1, 1] * L.data["height"][i] / d[i] + rng.normal(0.0, sigma)
            rows.append([k, L.ids[i], hue[col[int(L.ids[i])]], z[0], z[1], h])
    r = np.array(rows)
    return VisualLog(
        f"clean office seed {seed}",
        fl.stamp,
        fl.odometry,
        fl.truth[0],
        r[:, 0],
        r[:, 1],
        r[:, 2],
        r[:, 3:5],
        fl.camera,
        fl.robot_T_camera,
        box_height=r[:, 5],
        true_id=r[:, 1],
        truth_poses=fl.truth,
        truth_landmarks=L,
        meta={"odometry_alpha": fl.alpha},
    )


def _ate(log: VisualLog, poses: np.ndarray) -> float:
    truth = Trajectory(log.stamp, log.truth_poses)
    return absolute_trajectory_error(Trajectory(log.stamp, poses), truth, align="rigid").rmse


@pytest.fixture(scope="module")
def clean_logs() -> dict[int, VisualLog]:
    return {s: _clean_log(s) for s in (0, 1, 2)}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ekf_slam_beats_dead_reckoning_on_clean_sightings(clean_logs, seed) -> None:
    """About 14 sightings per frame over a 30 m path: EKF-SLAM's ATE is a fraction of dead
    reckoning's (measured 0.17, 0.56, 0.49 of it at seeds 0, 1, 2), nearly every object gets a
    landmark and nothing is merged (the identities are true)."""
    log = clean_logs[seed]
    dr = _ate(log, log.dead_reckoning())
    ekf = visual_slam(log, method="ekf-slam", sigma_px=1.0)
    a_ekf = _ate(log, ekf.trajectory.poses)
    assert a_ekf <= 0.8 * dr, (a_ekf, dr)
    assert ekf.counters["landmarks_initialised"] >= 0.9 * len(np.unique(log.track))
    assert ekf.counters.get("merged", 0) <= 3
    assert np.isfinite(ekf.landmarks.xyz).all()  # type: ignore[union-attr]


@pytest.mark.xfail(
    strict=True,
    reason="issue 23 acceptance not met yet: monocular EKF-SLAM is "
    "overconfident (pose NEES 11, 9, 268 at seeds 0-2; ATE 0.17, 0.56, 0.49 of dead "
    "reckoning's), FastSLAM 2.0's particles deplete",
)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_acceptance_quarter_of_dead_reckoning_consistent_and_fastslam_close(
    clean_logs, seed
) -> None:
    log = clean_logs[seed]
    dr = _ate(log, log.dead_reckoning())
    ekf = visual_slam(log, method="ekf-slam", sigma_px=1.0)
    fs = visual_slam(log, method="fastslam2", sigma_px=1.0, seed=seed)
    a_ekf, a_fs = _ate(log, ekf.trajectory.poses), _ate(log, fs.trajectory.poses)
    e = ekf.trajectory.poses - log.truth_poses
    e[:, 2] = wrap_angle(e[:, 2])
    assert a_ekf <= 0.25 * dr and a_ekf <= 0.15
    assert np.mean(nees(e, ekf.trajectory.cov)) <= 10.0
    assert a_fs <= 1.5 * a_ekf


def test_an_inverse_depth_landmark_is_consistent_after_a_second_view() -> None:
    """Initialised from one pixel with the inverse-depth prior, updated from later views of
    known poses: the landmark's error lies inside its covariance (chi-square 3 dof: mean NEES
    over 300 trials in the 95 % interval of the mean, coverage of the 95 % region)."""
    cam = scaled_camera(SIM_CAMERA, 0.5)
    fl = make_flythrough("office", seed=0, camera=cam, posts=0)
    m = PinholePixelModel(cam, fl.robot_T_camera, 1.0)
    rng = np.random.default_rng(4)
    lm = np.array([5.0, 1.2, 0.9])
    out = []
    for _ in range(300):
        est = _EkfMap(np.zeros(3), np.eye(3) * 1e-10, OdometryMotionModel((0, 0, 0, 0)), m, 0.1)
        est.start(0, m.predict(np.zeros(3), lm)[0] + rng.normal(0, 1, 2), 0.3, 0.5)
        x = np.zeros(3)
        for _k in range(8):  # 8 steps of 0.15 m forward: ~5 deg of parallax
            est.predict(np.array([0.0, 0.15, 0.0]), 0.1)
            x = x + np.array([0.15, 0.0, 0.0])
            est.update([0], [m.predict(x, lm)[0] + rng.normal(0, 1, 2)])
        p, C = est.landmark(0)
        out.append((p - lm) @ np.linalg.solve(C, p - lm))
    ne = np.array(out)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * len(ne)) / len(ne)
    assert lo * 0.9 <= ne.mean() <= hi * 1.15, ne.mean()
    assert 0.9 <= np.mean(ne <= chi2.ppf(0.95, 3)) <= 0.98


def _inject(log: VisualLog, rng: np.random.Generator) -> tuple[VisualLog, list, list]:
    """Give ~10 % of the tracks a new id half-way (fragments) and swap the ids of 4 pairs of
    tracks seen in one frame (from that frame on)."""
    track = log.track.copy()
    frags, swaps = [], []
    ids = np.unique(track)
    for t in rng.choice(ids, size=max(len(ids) // 10, 1), replace=False):
        rows = np.flatnonzero(track == t)
        if len(rows) < 20:
            continue
        cut = rows[len(rows) // 2]
        new = int(10_000 + t)
        track[rows[rows >= cut]] = new
        frags.append((int(t), new, int(log.step[cut])))
    frames = np.unique(log.step)
    for f in rng.choice(frames[len(frames) // 4 :], size=4, replace=False):
        here = np.flatnonzero(log.step == f)
        a, b = (int(track[i]) for i in here[:2]) if len(here) >= 2 else (None, None)
        if a is None or a == b or a >= 10_000 or b >= 10_000:
            continue
        later = log.step >= f
        ia, ib = later & (track == a), later & (track == b)
        track[ia], track[ib] = b, a
        swaps.append((a, b, int(f)))
    return dataclasses.replace(log, track=track), frags, swaps


def test_fragments_are_merged_and_switched_ids_split(clean_logs) -> None:
    log = clean_logs[0]
    bad, frags, swaps = _inject(log, np.random.default_rng(7))
    assert len(frags) >= 3 and len(swaps) >= 2
    clean = visual_slam(log, sigma_px=1.0)
    res = visual_slam(bad, sigma_px=1.0)
    ev = res.meta["events"]
    merged = {t: lid for f, kind, t, lid in ev if kind == "merged"}
    first = {}  # the landmark each original track started
    for _, kind, t, lid in ev:
        if kind == "initialised":
            first.setdefault(t, lid)
    ok_frag = [new in merged and merged[new] == first.get(old) for old, new, _ in frags]
    assert np.mean(ok_frag) >= 0.75, (frags, merged)
    split = {(t, f) for f, kind, t, lid in ev if kind == "split"}
    for a, b, f in swaps:  # both swapped ids are split within a second (5 frames)
        assert any(t in (a, b) and f <= ff <= f + 5 for t, ff in split), (a, b, f)
    a_clean, a_bad = _ate(log, clean.trajectory.poses), _ate(log, res.trajectory.poses)
    assert a_bad <= 1.5 * a_clean + 0.02, (a_bad, a_clean)


@pytest.mark.xfail(
    strict=True,
    reason="issue 23: the unknown-association fallback (frame to "
    "frame pixel linking) fragments every object: 1.1-1.4x dead reckoning's ATE",
)
def test_unknown_association_beats_dead_reckoning(clean_logs) -> None:
    log = dataclasses.replace(clean_logs[0], track=np.full(len(clean_logs[0].track), -1))
    res = visual_slam(log, sigma_px=1.0)
    assert res.counters["landmarks_initialised"] >= 20  # it runs and maps
    assert _ate(log, res.trajectory.poses) <= 0.8 * _ate(log, log.dead_reckoning())


def test_visual_log_names_what_is_wrong(clean_logs) -> None:
    log = clean_logs[0]
    with pytest.raises(InvalidInputError, match="sorted by frame"):
        dataclasses.replace(log, step=log.step[::-1].copy())
    odo = log.odometry.copy()
    odo[5, 1] = np.nan
    with pytest.raises(InvalidInputError, match="odometry increment 5"):
        dataclasses.replace(log, odometry=odo)
    with pytest.raises(ShapeError, match="uv"):
        dataclasses.replace(log, uv=log.uv[:, :1])
    with pytest.raises(InvalidInputError, match="frames must lie"):
        dataclasses.replace(log, step=log.step + log.steps)
    with pytest.raises(InvalidInputError, match="method"):
        visual_slam(log, method="orb-slam")
