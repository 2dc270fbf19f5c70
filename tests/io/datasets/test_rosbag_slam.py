"""Landmark-SLAM logs in ROS bags: a simulated run written to a bag (MCAP and sqlite3) reads back
equal, `robopercept slam BAG --topics` reproduces the native run's metrics, sightings are
synchronised with odometry by stamp, and bad bags or topic specs are named."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from robopercept.cli.main import main
from robopercept.errors import DatasetFormatError, InvalidInputError
from robopercept.io.datasets.rosbag_slam import (
    SlamTopics,
    slamlog_from_bag,
    write_slam_bag,
)
from robopercept.io.datasets.simulated import slamlog_from_simulated
from robopercept.io.rosbag import SIGHTINGS_TYPE, BagWriter, bag_topics
from robopercept.io.rosbag import _yaw_quaternion as yaw_q
from robopercept.types import Trajectory


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from robopercept.sim.run import SimConfig, simulate

    out = tmp_path_factory.mktemp("slam_bag") / "sim"
    simulate("office", out, steps=300, seed=2, config=SimConfig(image_every=0, pinhole=False))
    return out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_simulated_slam_log_written_to_a_bag_reads_back_equal(
    tmp_path: Path, sim_run: Path, storage: str
) -> None:
    log = slamlog_from_simulated(sim_run)
    bag = write_slam_bag(tmp_path / "run", log, storage=storage)
    topics = bag_topics(bag)
    assert topics["/odom"] == ("nav_msgs/msg/Odometry", log.steps)
    assert topics["/ground_truth"][1] == log.steps
    assert topics["/landmark_sightings"] == (SIGHTINGS_TYPE, len(np.unique(log.meas_step)))
    back = slamlog_from_bag(bag)
    assert back.steps == log.steps
    np.testing.assert_allclose(back.stamp, log.stamp, atol=1e-9, rtol=0)  # integer ns
    np.testing.assert_allclose(back.odometry, log.odometry, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(back.meas_step, log.meas_step)
    np.testing.assert_array_equal(back.meas_id, log.meas_id)
    np.testing.assert_array_equal(back.meas_z, log.meas_z)
    np.testing.assert_allclose(back.start, log.start, atol=1e-12)
    np.testing.assert_allclose(back.truth.poses, log.truth.poses, atol=1e-12)
    np.testing.assert_array_equal(back.landmarks.ids, log.landmarks.ids)
    np.testing.assert_array_equal(back.landmarks.pos[:, :2], log.landmarks.pos[:, :2])
    # the simulator's noise parameters travel in custom_data: same models on the bag
    assert back.meta["source"] == "simulated" and back.meta["container"] == "rosbag"
    assert back.meta["alpha"] == log.meta["alpha"]
    assert back.meta["landmark_sensor"] == log.meta["landmark_sensor"]
    assert back.counters == {"sightings_outside_odometry": 0}


@pytest.mark.parametrize("method", ["ekf-slam", "fastslam2"])
def test_slam_on_a_bag_gives_the_native_runs_metrics(
    tmp_path: Path, sim_run: Path, method: str
) -> None:
    topics = SlamTopics(odom="/wheel_odom", sightings="/beacons")
    write_slam_bag(tmp_path / "run_bag", slamlog_from_simulated(sim_run), topics)
    spec = "odom=/wheel_odom, sightings=/beacons"
    native, bag = tmp_path / "native", tmp_path / "bag"
    assert main(["slam", str(sim_run), "--method", method, "--out", str(native), "--quiet"]) == 0
    args = ["slam", str(tmp_path / "run_bag"), "--topics", spec, "--method", method]
    assert main([*args, "--out", str(bag), "--quiet"]) == 0
    a = json.loads((native / "metrics.json").read_text())
    b = json.loads((bag / "metrics.json").read_text())
    assert b["meta"]["dataset"].endswith("run_bag") and b["meta"]["log"] == "bag:run_bag"
    keys = [k for k in a if k != "meta" and not k.startswith("loader_")]
    assert {"ate_rmse_m", "landmark_rmse_m", "nees_mean", "rpe_trans_m"} <= set(keys)
    for k in keys:
        assert b[k] == pytest.approx(a[k], rel=1e-8, abs=1e-12), k
    assert b["loader_sightings_outside_odometry"] == 0
    assert (bag / "trajectory.tum").is_file() and (bag / "report.html").is_file()


def _hand_bag(path: Path, *, record_reversed: bool = True) -> Path:
    """Odometry at 1 Hz along x (1 m/s), sightings at 0.5 s, 2.0 s and 9 s (outside), recorded
    in reverse order of their stamps; no custom_data."""
    w = BagWriter(path)
    T = w.T
    n = 4
    t_rec = (lambda t: 100.0 - t) if record_reversed else (lambda t: t)
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    for k in range(n):
        msg = T["nav_msgs/msg/Odometry"](
            header=w.header(float(k), "odom"),
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=w.pose(float(k), 0.0, 0.0, yaw_q(0.0)), covariance=np.zeros(36)
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                covariance=np.zeros(36),
            ),
        )
        w.add("/odom", "nav_msgs/msg/Odometry", t_rec(k), msg)
    sightings = [
        (2.0, [3], [4.0], [0.1]),
        (0.5, [1, 2], [2.0, 3.0], [0.5, -0.5]),
        (9.0, [7], [1.0], [0.0]),
    ]
    for t, ids, r, b in sightings:
        msg = T[SIGHTINGS_TYPE](
            header=w.header(t, "base_link"),
            ids=np.array(ids, np.int32),
            ranges=np.array(r, float),
            bearings=np.array(b, float),
        )
        w.add("/landmark_sightings", SIGHTINGS_TYPE, t_rec(t), msg)
    return w.close()


def test_sightings_are_attached_by_stamp_with_interpolated_odometry(tmp_path: Path) -> None:
    log = slamlog_from_bag(_hand_bag(tmp_path / "hand"))
    # steps: the odometry stamps plus the sighting at 0.5 s; the one at 9 s is outside
    np.testing.assert_allclose(log.stamp, [0.0, 0.5, 1.0, 2.0, 3.0], atol=1e-9)
    dr = log.dead_reckoning().poses
    np.testing.assert_allclose(dr[:, 0], [0.0, 0.5, 1.0, 2.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(dr[:, 1:], 0.0, atol=1e-12)
    np.testing.assert_array_equal(log.meas_step, [1, 1, 3])
    np.testing.assert_array_equal(log.meas_id, [1, 2, 3])
    np.testing.assert_array_equal(log.meas_z, [[2.0, 0.5], [3.0, -0.5], [4.0, 0.1]])
    assert log.counters == {"sightings_outside_odometry": 1}
    assert log.truth is None and log.landmarks is None
    assert log.meta["source"] == "rosbag"  # no custom_data: the generic noise models


def test_bag_slam_errors_name_the_problem(tmp_path: Path, sim_run: Path) -> None:
    bag = _hand_bag(tmp_path / "hand")
    with pytest.raises(InvalidInputError, match=r"no topic '/obs'.*/landmark_sightings"):
        slamlog_from_bag(bag, SlamTopics(sightings="/obs"))
    with pytest.raises(
        InvalidInputError,
        match=r"topic '/landmark_sightings' is robopercept_msgs.*expected nav_msgs",
    ):
        slamlog_from_bag(bag, SlamTopics(odom="/landmark_sightings"))
    for spec in ("odom", "wheels=/odom", "odom="):
        with pytest.raises(InvalidInputError, match="--topics: expected KEY=TOPIC"):
            SlamTopics.parse(spec)
    with pytest.raises(InvalidInputError, match="is not a ROS bag"):
        from robopercept.pipelines.slam import load_slam_dataset

        load_slam_dataset(sim_run, topics="odom=/x")
    assert main(["slam", "--topics", "odom=/x", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    # ground truth that does not cover the log
    log = slamlog_from_bag(bag)
    log.truth = Trajectory(log.stamp[:2], log.dead_reckoning().poses[:2])
    short = write_slam_bag(tmp_path / "short_truth", log)
    with pytest.raises(DatasetFormatError, match=r"covers 0.000-0.500 s, the log 0.000-3.000 s"):
        slamlog_from_bag(short)
