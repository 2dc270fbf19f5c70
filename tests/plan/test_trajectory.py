"""Joint trajectories: waypoints reached at rest, limits respected, derivatives consistent."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.plan.trajectory import quintic, trapezoidal

WAYPOINTS = np.array([[0.0, 0.0, 0.0], [1.0, -0.5, 0.1], [1.0, -0.5, 0.1], [0.2, 0.3, 2.0]])
V, A = np.array([1.0, 0.5, 2.0]), np.array([2.0, 1.0, 3.0])


@pytest.mark.parametrize("profile", [trapezoidal, quintic])
def test_profiles_reach_waypoints_at_rest_within_limits(profile):
    tr = profile(WAYPOINTS, v_max=V, a_max=A, dt=0.001)
    for end, wp in zip(tr.segment_end, WAYPOINTS[1:], strict=True):
        k = int(np.argmin(np.abs(tr.t - end)))
        assert np.abs(tr.q[k] - wp).max() < 1e-9
        assert np.abs(tr.qd[k]).max() < 1e-9
    assert np.all(np.abs(tr.qd) <= V + 1e-9)
    assert np.all(np.abs(tr.qdd) <= A + 1e-9)
    # velocity is the derivative of position (central differences, 1 ms samples)
    fd = np.gradient(tr.q, tr.t, axis=0)
    assert np.abs(fd - tr.qd).max() < 2e-3
    # time-optimal for its shape: some joint hits its velocity or acceleration limit on each leg
    for k, (t0, t1) in enumerate(zip(np.r_[0, tr.segment_end[:-1]], tr.segment_end, strict=True)):
        if np.allclose(WAYPOINTS[k], WAYPOINTS[k + 1]):
            assert t1 == t0
            continue
        m = (tr.t >= t0) & (tr.t <= t1)
        hit = np.isclose(np.abs(tr.qd[m]).max(0), V, rtol=1e-3) | np.isclose(
            np.abs(tr.qdd[m]).max(0), A, rtol=2e-2
        )
        assert hit.any()


def test_trapezoid_duration_matches_the_closed_form():
    # one joint, 2 rad at 1 rad/s and 2 rad/s^2: 0.5 s up, 1.5 s cruise, 0.5 s down
    tr = trapezoidal([[0.0], [2.0]], v_max=1.0, a_max=2.0, dt=0.01)
    assert tr.duration == pytest.approx(2.5)
    # too short to cruise: triangular, 2 * sqrt(0.2 / 2)
    tri = trapezoidal([[0.0], [0.2]], v_max=1.0, a_max=2.0)
    assert tri.duration == pytest.approx(2 * np.sqrt(0.1))


def test_bad_trajectory_input():
    with pytest.raises(InvalidInputError, match="waypoints"):
        trapezoidal([[0.0, 1.0]])
    with pytest.raises(InvalidInputError, match="positive"):
        quintic(WAYPOINTS, v_max=0.0)
    with pytest.raises(InvalidInputError, match="waypoints"):
        quintic([[0.0], [np.nan]])
