"""ATE/RPE/Umeyama/NEES; cross-checked against evo (GPL, installed by the Makefile as a test
oracle only)."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.errors import InvalidInputError
from robopercept.eval.trajectory import (
    absolute_trajectory_error,
    landmark_rmse,
    mean_nees_interval,
    nees,
    relative_pose_error,
    umeyama,
)
from robopercept.io.tum import se2_to_tum
from robopercept.types import Landmarks, Trajectory


def _pair(seed: int = 0) -> tuple[Trajectory, Trajectory]:
    rng = np.random.default_rng(seed)
    t = np.arange(300) * 0.1
    th = np.cumsum(rng.normal(0, 0.05, 300))
    xy = np.cumsum(np.column_stack([np.cos(th), np.sin(th)]) * 0.1, axis=0)
    ref = Trajectory(t, np.column_stack([xy, th]))
    # estimate: rotated + shifted copy with noise
    a = 0.3
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    exy = xy @ R.T + [2.0, -1.0] + rng.normal(0, 0.05, xy.shape)
    est = Trajectory(t, np.column_stack([exy, th + a + rng.normal(0, 0.01, 300)]))
    return est, ref


def test_umeyama_recovers_a_similarity() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3))
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R *= np.sign(np.linalg.det(R))
    b = 2.5 * a @ R.T + [1, 2, 3]
    Rh, th, s = umeyama(a, b, with_scale=True)
    assert np.allclose(Rh, R) and np.allclose(th, [1, 2, 3]) and s == pytest.approx(2.5)
    with pytest.raises(InvalidInputError, match="at least 2"):
        umeyama(a[:1], b[:1])


def test_ate_alignment_removes_the_rigid_offset() -> None:
    est, ref = _pair()
    raw = absolute_trajectory_error(est, ref, "none")
    al = absolute_trajectory_error(est, ref, "rigid")
    assert raw.rmse > 1.0
    assert al.rmse == pytest.approx(0.05 * np.sqrt(2), rel=0.15)
    assert np.degrees(np.arctan2(al.rotation[1, 0], al.rotation[0, 0])) == pytest.approx(
        -np.degrees(0.3), abs=0.5
    )
    assert al.heading_rmse < 0.02


def _evo(traj: Trajectory):
    from evo.core.trajectory import PoseTrajectory3D

    tum = se2_to_tum(traj.poses)
    return PoseTrajectory3D(tum[:, :3], tum[:, [6, 3, 4, 5]], traj.stamp)


def test_ate_and_rpe_match_evo() -> None:
    pytest.importorskip("evo", reason="evo is the test oracle (installed by the Makefile)")
    from evo.core import metrics

    est, ref = _pair(1)
    e, r = _evo(est), _evo(ref)
    e.align(r, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((r, e))
    ours = absolute_trajectory_error(est, ref, "rigid")
    assert ours.rmse == pytest.approx(ape.get_statistic(metrics.StatisticsType.rmse), rel=1e-9)
    e, r = _evo(est), _evo(ref)
    for delta in (1, 10):
        for rel, attr in (
            (metrics.PoseRelation.translation_part, "trans_rmse"),
            (metrics.PoseRelation.rotation_angle_rad, "rot_rmse"),
        ):
            rpe = metrics.RPE(rel, delta=delta, delta_unit=metrics.Unit.frames, all_pairs=True)
            rpe.process_data((r, e))
            ours_rpe = relative_pose_error(est, ref, delta=delta)
            assert getattr(ours_rpe, attr) == pytest.approx(
                rpe.get_statistic(metrics.StatisticsType.rmse), rel=1e-7
            )


def test_associate_interpolates_the_reference() -> None:
    est, ref = _pair(2)
    sub = est[::3]
    a = absolute_trajectory_error(sub, ref, "rigid")
    assert len(a.errors) == len(sub)
    with pytest.raises(InvalidInputError, match="inside the reference span"):
        absolute_trajectory_error(Trajectory(np.array([100.0, 101.0]), np.zeros((2, 3))), ref)
    with pytest.raises(InvalidInputError, match="without ground truth"):
        absolute_trajectory_error(est, None)  # type: ignore[arg-type]


def test_landmark_rmse_after_alignment_and_nees() -> None:
    truth = Landmarks(np.arange(5), xy=np.array([[0, 0], [1, 0], [0, 2], [3, 3], [-1, 2.0]]))
    a = 0.5
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    est = Landmarks(np.array([4, 3, 2, 1, 9]), xy=truth.xy[[4, 3, 2, 1, 0]] @ R.T + 5.0)
    r, k, _ = landmark_rmse(est, truth)
    assert k == 4 and r < 1e-9
    rng = np.random.default_rng(0)
    C = np.array([[0.04, 0.01], [0.01, 0.09]])
    e = rng.multivariate_normal([0, 0], C, size=20000)
    n = nees(e, np.tile(C, (20000, 1, 1)))
    lo, hi = mean_nees_interval(2, 20000)
    assert lo < n.mean() < hi


def test_se3_ate_alignment_rotates_every_pose() -> None:
    """SE(3) trajectories align like their planar versions (the rotation of every row's
    orientation used to raise: SO3.from_quat took one quaternion)."""
    est, ref = _pair(1)
    e3, r3 = (Trajectory(t.stamp, se2_to_tum(t.poses)) for t in (est, ref))
    a2 = absolute_trajectory_error(est, ref, "rigid")
    a3 = absolute_trajectory_error(e3, r3, "rigid")
    assert a3.rmse == pytest.approx(a2.rmse, rel=0.02)
    yaw = 2 * np.arctan2(a3.aligned.poses[:, 5], a3.aligned.poses[:, 6])
    err = np.angle(np.exp(1j * (yaw - ref.poses[:, 2])))
    assert np.sqrt(np.mean(err**2)) < 0.02
    r2 = relative_pose_error(est, ref, delta=5)
    r3 = relative_pose_error(e3, r3, delta=5)  # the SE(3) path named E.t / E.R: AttributeError
    assert r3.trans_rmse == pytest.approx(r2.trans_rmse, rel=1e-6)
    assert r3.rot_rmse == pytest.approx(r2.rot_rmse, rel=1e-6)
