"""eval.tracking: pose errors, recovery after occlusion, per-sequence scores."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.eval.tracking import pose_error, recovery_frames, score_tracking
from robopercept.geometry import SE3


def test_pose_error_known_values() -> None:
    a = SE3.exp([0.1, 0.2, 0.3, 0.0, 0.0, 0.0])
    b = SE3.exp([0.1, 0.2, 0.303, 0.0, 0.0, np.deg2rad(2.0)])
    dm, dr = pose_error(a, b)
    assert dm == pytest.approx(np.linalg.norm(a.translation - b.translation))
    assert np.rad2deg(dr) == pytest.approx(2.0)
    assert pose_error(a, a) == (0.0, 0.0)


def test_recovery_frames() -> None:
    occ = np.zeros(10, bool)
    occ[3:6] = True
    lost = occ.copy()
    assert recovery_frames(lost, occ) == 0
    lost[6:8] = True
    assert recovery_frames(lost, occ) == 2
    lost[:] = True
    assert recovery_frames(lost, occ) is None
    assert recovery_frames(lost, np.zeros(10, bool)) is None


def test_score_leaves_lost_frames_out_and_is_strict_json() -> None:
    truth = [SE3.exp([0, 0, 0.3 + 0.01 * k, 0, 0, 0]) for k in range(4)]
    est = [t @ SE3.exp([0.001, 0, 0, 0, 0, 0]) for t in truth]
    est[2] = SE3.exp([1.0, 0, 0, 0, 0, 0])  # a lost frame's stale pose
    s = score_tracking(est, truth, lost=[False, False, True, False])
    assert s.median_mm == pytest.approx(1.0)
    assert np.isnan(s.err_m[2]) and s.lost_frames == 1
    d = s.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["median_mm"] == pytest.approx(1.0) and d["lost_frames"] == 1
    every = score_tracking(est, truth, lost=[True] * 4).to_dict()
    assert every["median_mm"] is None
    json.dumps(every, allow_nan=False)


def test_bad_inputs() -> None:
    t = [SE3()] * 3
    with pytest.raises(InvalidInputError, match="2 estimates for 3"):
        score_tracking(t[:2], t)
    with pytest.raises(InvalidInputError, match="one flag per frame"):
        score_tracking(t, t, lost=[False])
