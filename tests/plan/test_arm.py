"""Arm kinematics: FK against known poses and other parameterisations, the Jacobian against
finite differences, DLS IK on 1000 random reachable poses, analytic planar IK, teleoperation."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.core.errors import DatasetFormatError, ShapeError
from robopercept.core.status import Status
from robopercept.plan.arm import (
    SerialArm,
    panda_arm,
    planar_arm,
    planar_ik,
    reachability_map,
    resolved_rate_step,
)


def _random_q(arm: SerialArm, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return arm.limits[:, 0] + rng.random((n, arm.n_joints)) * np.diff(arm.limits, axis=1)[:, 0]


def _rot_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    r = a[..., :3, :3] @ np.swapaxes(b[..., :3, :3], -1, -2)
    return np.arccos(np.clip((np.trace(r, axis1=-2, axis2=-1) - 1) / 2, -1, 1))


def test_panda_zero_pose_and_planar_arm_fk_match_hand_computation():
    pose = panda_arm().fk(np.zeros(7))
    # published: flange at x = 0.088, z = 0.333 + 0.316 + 0.384 - 0.107 at q = 0, pointing down
    assert np.allclose(pose[:3, 3], [0.088, 0.0, 0.926], atol=1e-12)
    assert np.allclose(pose[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)
    arm = planar_arm([0.4, 0.3, 0.15])
    q = _random_q(arm, 50, 0)
    c1, c12, c123 = np.cos(q[:, 0]), np.cos(q[:, :2].sum(1)), np.cos(q.sum(1))
    s1, s12, s123 = np.sin(q[:, 0]), np.sin(q[:, :2].sum(1)), np.sin(q.sum(1))
    x = 0.4 * c1 + 0.3 * c12 + 0.15 * c123
    y = 0.4 * s1 + 0.3 * s12 + 0.15 * s123
    assert np.allclose(arm.fk(q)[:, :2, 3], np.stack([x, y], 1), atol=1e-12)


@pytest.mark.parametrize("make", [panda_arm, planar_arm])
def test_jacobian_matches_finite_differences(make):
    arm = make()
    q = _random_q(arm, 20, 1)
    jac = arm.jacobian(q)
    eps = 1e-6
    for i in range(arm.n_joints):
        dq = np.zeros(arm.n_joints)
        dq[i] = eps
        tp, tm = arm.fk(q + dq), arm.fk(q - dq)
        dv = (tp[:, :3, 3] - tm[:, :3, 3]) / (2 * eps)
        dr = tp[:, :3, :3] @ tm[:, :3, :3].transpose(0, 2, 1)
        dw = np.stack(
            [dr[:, 2, 1] - dr[:, 1, 2], dr[:, 0, 2] - dr[:, 2, 0], dr[:, 1, 0] - dr[:, 0, 1]], 1
        )
        assert np.abs(jac[:, :3, i] - dv).max() < 1e-8
        assert np.abs(jac[:, 3:, i] - dw / (4 * eps)).max() < 1e-8


def test_standard_and_modified_dh_and_urdf_describe_the_same_arm(tmp_path):
    lengths = [0.4, 0.3, 0.15]
    std = planar_arm(lengths)
    mod = SerialArm.from_dh(
        np.array([[0, 0, 0, 0], [0.4, 0, 0, 0], [0.3, 0, 0, 0]], float),
        np.tile([-np.pi, np.pi], (3, 1)),
        modified=True,
        tool=np.array([[1, 0, 0, 0.15], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]),
    )
    urdf = tmp_path / "planar.urdf"
    urdf.write_text(
        """<robot name="planar">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3.14159" upper="3.14159"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.14159" upper="3.14159"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-3.14159" upper="3.14159"/></joint>
  <joint name="flange" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0.15 0 0"/></joint>
</robot>"""
    )
    from_urdf = SerialArm.from_urdf(urdf)
    assert from_urdf.names == ("j1", "j2", "j3")
    q = _random_q(std, 30, 2)
    assert np.allclose(std.fk(q), mod.fk(q), atol=1e-12)
    assert np.allclose(std.fk(q), from_urdf.fk(q), atol=1e-12)
    bad = tmp_path / "bad.urdf"
    bad.write_text(urdf.read_text().replace('type="revolute"', 'type="prismatic"', 1))
    with pytest.raises(DatasetFormatError, match="prismatic"):
        SerialArm.from_urdf(bad)
    (tmp_path / "broken.urdf").write_text("<robot><joint")
    with pytest.raises(DatasetFormatError, match=r"broken\.urdf"):
        SerialArm.from_urdf(tmp_path / "broken.urdf")


@pytest.mark.parametrize("seed", [0, 1])
def test_ik_on_1000_random_reachable_panda_poses(seed):
    arm = panda_arm()
    q = _random_q(arm, 1000, 100 + seed)
    target = arm.fk(q)
    res = arm.ik(target, seed=seed)
    got = arm.fk(res.q)
    pos = np.linalg.norm(got[:, :3, 3] - target[:, :3, 3], axis=1)
    ang = np.degrees(_rot_angle(got, target))
    in_limits = np.all((res.q >= arm.limits[:, 0]) & (res.q <= arm.limits[:, 1]), axis=1)
    good = (pos < 1e-3) & (ang < 0.5) & in_limits
    # measured: 99.7 % (seed 5), the remaining ones report `unreachable`
    assert good.mean() >= 0.99
    assert np.all(good[res.ok])  # a reported success is a real one
    assert np.allclose(res.position_error, pos, atol=1e-9)


def test_ik_unreachable_targets_get_a_status_not_garbage():
    arm = panda_arm()
    target = arm.fk(_random_q(arm, 20, 3))
    target[:, :3, 3] += [2.0, 0.0, 0.0]  # 2 m beyond: the arm reaches 0.855 m
    res = arm.ik(target, restarts=2)
    assert np.all(res.status == Status.UNREACHABLE)
    assert np.all(res.position_error > 0.5)
    assert np.all((res.q >= arm.limits[:, 0]) & (res.q <= arm.limits[:, 1]))
    with pytest.raises(ShapeError, match="target"):
        arm.ik(np.eye(3))
    with pytest.raises(ShapeError, match="q"):
        arm.fk(np.zeros(6))


def test_position_only_ik_and_null_space_task():
    arm = panda_arm()
    q = _random_q(arm, 200, 4)
    target = arm.fk(q)
    res = arm.ik(target, position_only=True)
    got = arm.fk(res.q)
    assert np.mean(np.linalg.norm(got[:, :3, 3] - target[:, :3, 3], axis=1) < 1e-3) >= 0.99
    # the null-space pull keeps the redundant arm nearer mid-range at the same task accuracy
    pulled = arm.ik(target, position_only=True, null_gain=0.2)
    mid = arm.limits.mean(1)
    span = np.diff(arm.limits, axis=1)[:, 0]
    ok = res.ok & pulled.ok
    assert ok.mean() > 0.9
    dev = lambda qq: np.abs((qq[ok] - mid) / span).mean()  # noqa: E731
    assert dev(pulled.q) < dev(res.q)


def test_planar_analytic_ik_gives_both_elbows_and_flags_out_of_reach():
    lengths = [0.4, 0.3, 0.15]
    arm = planar_arm(lengths)
    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 3)
        pose = arm.fk(q)
        phi = np.arctan2(pose[1, 0], pose[0, 0])
        sols, valid = planar_ik(lengths, pose[0, 3], pose[1, 3], phi)
        assert valid.all()
        for s in sols:
            assert np.allclose(arm.fk(s), pose, atol=1e-9)
        assert np.any(np.all(np.isclose(np.angle(np.exp(1j * (sols - q))), 0, atol=1e-7), axis=1))
    _, valid = planar_ik(lengths, 2.0, 0.0, 0.0)
    assert not valid.any()


def test_resolved_rate_teleoperation_follows_a_straight_line():
    arm = panda_arm()
    q = np.array([0.0, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8])
    start = arm.fk(q)
    v = np.array([0.05, 0.02, -0.03, 0, 0, 0])  # m/s
    for _ in range(100):
        q = resolved_rate_step(arm, q, v, 0.02)
    end = arm.fk(q)
    assert np.linalg.norm(end[:3, 3] - (start[:3, 3] + v[:3] * 2.0)) < 2e-3
    assert np.degrees(_rot_angle(end, start)) < 0.5


def test_reachability_map_covers_the_panda_workspace():
    arm = panda_arm()
    counts, lo = reachability_map(arm, resolution=0.1, n_samples=40_000)
    reached = np.argwhere(counts > 0) * 0.1 + lo + 0.05
    r = np.linalg.norm(reached - [0, 0, 0.333], axis=1)
    assert r.max() < 0.855 + 0.2  # published reach 855 mm (+ the voxel size)
    assert counts.sum() == 40_000
