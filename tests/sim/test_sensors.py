import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import angle_diff
from robopercept.sim.robot import drive_waypoints
from robopercept.sim.sensors import RangeBearingSensor
from robopercept.sim.world import RobotSpec, Surface, Wall, World, load_scenario
from robopercept.types import Landmarks


def _world():
    w = World(
        "lm", walls=[Wall(np.array([[3.0, -1.0], [3.0, 1.0]]), 2.0, Surface(np.array([200.0] * 3)))]
    )
    w.landmarks = Landmarks(
        np.array([1, 2, 3, 4]), xy=np.array([[2.0, 0.5], [5.0, 0.0], [0.0, 2.0], [-4.0, 0.0]])
    )
    w.landmark_radius = np.full(4, 0.1)
    w.landmark_height = np.full(4, 1.5)
    w.landmark_color = np.full((4, 3), 200.0)
    return w


def test_visibility_fov_range_occlusion():
    w = _world()
    sensor = RangeBearingSensor(fov=np.deg2rad(180), max_range=6.0)
    idx, r, b = sensor.visible(np.array([0.0, 0.0, 0.0]), w)
    # 1 visible, 2 behind the wall, 3 at +90 deg on the edge of the FOV, 4 behind the robot
    assert w.landmarks.ids[idx].tolist() == [1, 3]
    np.testing.assert_allclose(r, [np.hypot(2, 0.5), 2.0])
    np.testing.assert_allclose(b, [np.arctan2(0.5, 2), np.pi / 2])


def test_noise_statistics_and_clutter():
    w = _world()
    sensor = RangeBearingSensor(
        max_range=6.0, sigma_range=0.1, sigma_bearing=0.02, p_detect=0.7, clutter=1.5
    )
    rng = np.random.default_rng(0)
    dr, db, det, nclutter, n = [], [], 0, 0, 4000
    for _ in range(n):
        m = sensor.measure(np.array([0.0, 0.0, 0.0]), w, rng)
        one = m.true_ids == 1
        det += one.sum()
        nclutter += (m.true_ids == -1).sum()
        dr.extend(m.range[one] - np.hypot(2, 0.5))
        db.extend(angle_diff(m.bearing[one], np.arctan2(0.5, 2)))
        assert np.all(m.ids[m.true_ids == -1] == -1)
    assert abs(det / n - 0.7) < 0.03 and abs(nclutter / n - 1.5) < 0.08
    assert abs(np.std(dr) - 0.1) < 0.01 and abs(np.std(db) - 0.02) < 0.002
    anon = RangeBearingSensor(identities=False).measure(np.zeros(3), w, rng)
    assert np.all(anon.ids == -1) and np.any(anon.true_ids >= 0)
    with pytest.raises(InvalidInputError):
        RangeBearingSensor(fov=-0.5)
    with pytest.raises(InvalidInputError):
        RangeBearingSensor(p_detect=1.5)


def test_waypoint_follower_reaches_waypoints():
    spec = RobotSpec(
        np.array([0.0, 0.0, 0.0]),
        np.array([[3.0, 0.0], [3.0, 3.0], [0.0, 3.0]]),
        speed=0.5,
        turn_rate=1.0,
    )
    d = drive_waypoints(spec, 400, rate=10.0, loop=False)
    for wp in spec.waypoints:
        assert np.min(np.linalg.norm(d.poses[:, :2] - wp, axis=1)) < 0.15
    assert np.all(d.v <= 0.5 + 1e-12) and np.all(np.abs(d.w) <= 1.0 + 1e-12)
    office = load_scenario("office")
    run = drive_waypoints(office.robot, 600)
    assert np.all(office.clearance(run.poses[:, :2]) > 0.1)  # never drives through furniture


def test_command_noise_statistics():
    spec = RobotSpec(np.array([0.0, 0.0, 0.0]), np.array([[300.0, 0.0]]), speed=0.5)
    d = drive_waypoints(
        spec, 5001, rate=10.0, command_noise=(0.05, 0.03), rng=np.random.default_rng(1), loop=False
    )
    moving = (d.v != 0) | (d.w != 0)
    assert moving.sum() > 4000
    assert abs(np.std(d.v_true[moving] - d.v[moving]) - 0.05) < 0.003
    assert abs(np.std(d.w_true[moving] - d.w[moving]) - 0.03) < 0.002
