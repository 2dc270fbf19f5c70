"""PBVS: the law's convergence from random starts with a noisy pose measurement, saturation,
the pre-push goal; and the tower fit started from a prior pose (tracking)."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3, SO3
from robopercept.pose.servo import integrate, pbvs, pre_push_pose
from robopercept.pose.tower import fit_tower, slot_pose
from robopercept.sim.datasets.jenga import look_at, render_jenga


def _noisy(T: SE3, rng: np.random.Generator, sigma_m: float, sigma_rad: float) -> SE3:
    return T @ SE3(SO3.exp(rng.normal(0, sigma_rad, 3)), rng.normal(0, sigma_m, 3))


def test_pbvs_converges_from_random_starts_with_a_noisy_measurement() -> None:
    rng = np.random.default_rng(0)
    target = slot_pose(6, 1)  # tower_T_block
    goal = pre_push_pose(target, standoff=0.12)  # tower_T_camera
    des = goal.inverse() @ target  # desired camera_T_block
    for _ in range(10):
        az, el, d = rng.uniform(-0.8, 0.8), rng.uniform(0.0, 0.6), rng.uniform(0.3, 0.7)
        eye = target.translation + d * np.array(
            [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
        )
        wTc = look_at(eye, target.translation + rng.normal(0, 0.03, 3), roll=rng.normal(0, 0.2))
        for _ in range(200):
            meas = _noisy(wTc.inverse() @ target, rng, 0.0002, np.deg2rad(0.05))
            cmd = pbvs(meas, des, gain=2.0, v_max=0.1, w_max=0.6)
            if cmd.converged:
                break
            wTc = integrate(wTc, cmd, 0.1)
        err = des @ (wTc.inverse() @ target).inverse()
        assert cmd.converged
        assert np.linalg.norm(err.translation) <= 0.002
        assert np.rad2deg(np.linalg.norm(err.rotation.log())) <= 1.0


def test_pbvs_saturation_keeps_the_direction() -> None:
    des = SE3(SO3.identity(), np.array([0.0, 0.0, 0.1]))
    far = SE3(SO3.exp([0.0, 0.3, 0.0]), np.array([0.2, 0.0, 0.5]))
    free = pbvs(far, des, gain=1.0, v_max=10, w_max=10)
    sat = pbvs(far, des, gain=1.0, v_max=0.05, w_max=10)
    assert sat.saturated and not free.saturated
    assert np.isclose(np.linalg.norm(sat.v), 0.05)
    assert np.allclose(
        sat.twist / np.linalg.norm(sat.twist), free.twist / np.linalg.norm(free.twist)
    )
    with pytest.raises(InvalidInputError, match="must be > 0"):
        pbvs(far, des, gain=0.0)


def test_pre_push_pose_looks_at_the_end_face() -> None:
    block = slot_pose(5, 2)  # odd level: along y
    cam = pre_push_pose(block, standoff=0.1, end=-1)
    face = block.translation - block.rotation.matrix[:, 0] * 0.0375
    assert np.isclose(np.linalg.norm(cam.translation - face), 0.1)
    z = cam.rotation.matrix[:, 2]
    assert np.allclose(z, block.rotation.matrix[:, 0])  # towards the -x end face: along +x
    assert cam.rotation.matrix[2, 1] < -0.99  # image y down = tower z down
    with pytest.raises(InvalidInputError, match="end"):
        pre_push_pose(block, end=0)


def test_tower_fit_from_a_prior_pose() -> None:
    """Tracking start: the fit from the previous frame's pose (2 deg, 1 cm off) needs no
    silhouette search and keeps the given frame."""
    rng = np.random.default_rng(3)
    for idx in (0, 1):
        s = render_jenga(5, idx)
        cTw = s.world_T_camera.inverse()
        n = max(b.level for b in s.blocks) + 1
        prior = _noisy(cTw, rng, 0.006, np.deg2rad(1.2))
        fit = fit_tower(s.instance, s.camera, levels=n, prior=prior)
        e = fit.camera_T_tower.inverse() @ cTw
        # the same solution as the fit without a prior (measured 0.21 deg / 3.6 mm and
        # 0.39 deg / 0.6 mm; without the prior 0.21 / 3.6 and 0.46 / 0.6)
        assert np.rad2deg(np.linalg.norm(e.rotation.log())) <= 0.6
        assert np.linalg.norm(e.translation) <= 0.005
    with pytest.raises(InvalidInputError, match="needs levels"):
        fit_tower(s.instance, s.camera, prior=prior)
