"""Pure pursuit on a unicycle: stays near the path and arrives."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.geometry.kinematics import unicycle_step
from robopercept.plan.follow import PurePursuit


def _track(path: np.ndarray, start: np.ndarray, steps: int = 2000, dt: float = 0.05):
    ctrl = PurePursuit(path, speed=0.5, lookahead=0.3, goal_tolerance=0.05)
    pose = start.astype(float)
    poses = [pose]
    for _ in range(steps):
        v, w, done = ctrl.command(pose)
        if done:
            return np.array(poses), True
        assert abs(w) <= ctrl.max_turn_rate + 1e-9
        pose = unicycle_step(pose[None], v, w, dt)[0]
        poses.append(pose)
    return np.array(poses), False


def _dist_to_path(p: np.ndarray, path: np.ndarray) -> np.ndarray:
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.einsum("nsk,sk->ns", p[:, None] - a, ab) / np.einsum("sk,sk->s", ab, ab), 0, 1)
    return np.linalg.norm(p[:, None] - (a + t[..., None] * ab), axis=2).min(1)


def test_follows_an_l_shaped_path_with_rounded_corner():
    leg1 = np.stack([np.linspace(0, 4, 81), np.zeros(81)], 1)
    ang = np.linspace(-np.pi / 2, 0, 30)
    arc = np.stack([4 + 0.5 * np.cos(ang), 0.5 + 0.5 * np.sin(ang)], 1)
    leg2 = np.stack([np.full(61, 4.5), np.linspace(0.5, 3.5, 61)], 1)
    path = np.concatenate([leg1, arc[1:], leg2[1:]])
    poses, arrived = _track(path, np.array([0.0, 0.1, 0.3]))
    assert arrived
    assert np.linalg.norm(poses[-1, :2] - path[-1]) <= 0.05
    assert _dist_to_path(poses[:, :2], path).max() < 0.12  # corner cutting of the lookahead


def test_turns_on_the_spot_when_facing_away_and_validates():
    path = np.stack([np.linspace(0, 2, 41), np.zeros(41)], 1)
    ctrl = PurePursuit(path)
    v, w, done = ctrl.command([0.0, 0.0, np.pi])
    assert v == 0.0 and w != 0.0 and not done
    poses, arrived = _track(path, np.array([0.0, 0.0, np.pi]))
    # it leaves the spot once within 1 rad of the lookahead point: an arc of <= 0.1 m aside
    assert arrived and _dist_to_path(poses[:, :2], path).max() < 0.12
    with pytest.raises(InvalidInputError, match="path"):
        PurePursuit(np.zeros((1, 2)))
    with pytest.raises(InvalidInputError, match="speed"):
        PurePursuit(path, speed=0.0)
