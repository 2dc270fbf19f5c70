"""`--mcap` on the pipelines: the run's results re-opened from the MCAP file and checked against
the run's own files (topics, message counts, poses, stamps)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from robopercept.cli.main import main
from robopercept.io.datasets.simulated import laserlog_from_simulated
from robopercept.io.rosbag import _messages, bag_topics
from robopercept.io.tum import read_tum


def test_slam_mcap_holds_the_trajectory_and_the_map(tmp_path: Path) -> None:
    out, mcap = tmp_path / "s", tmp_path / "slam.mcap"
    assert (
        main(
            [
                "slam",
                "--steps",
                "60",
                "--method",
                "ekf-slam",
                "--quiet",
                "--out",
                str(out),
                "--mcap",
                str(mcap),
            ]
        )
        == 0
    )
    topics = bag_topics(mcap)
    est = read_tum(out / "trajectory.tum")
    assert topics["/robopercept/estimate/pose"] == ("geometry_msgs/msg/PoseStamped", len(est))
    assert topics["/robopercept/estimate/path"][1] == 1 and topics["/tf"][1] == len(est)
    got = np.array(
        [
            [t, m.pose.position.x, m.pose.position.y]
            for t, m in _messages(
                mcap, "/robopercept/estimate/pose", ("geometry_msgs/msg/PoseStamped",)
            )
        ]
    )
    assert np.allclose(got[:, 0], est.stamp, atol=1e-9) and np.allclose(
        got[:, 1:], est.poses[:, :2]
    )
    ((_, arr),) = list(
        _messages(mcap, "/robopercept/landmarks", ("visualization_msgs/msg/MarkerArray",))
    )
    n = len((out / "landmarks.csv").read_text().splitlines()) - 1
    assert len(arr.markers) == 2 * n and {m.ns for m in arr.markers} == {"landmark", "2-sigma"}


def test_map_and_track_mcap(tmp_path: Path) -> None:
    mcap = tmp_path / "map.mcap"
    assert (
        main(["map", "--steps", "60", "--quiet", "--out", str(tmp_path / "m"), "--mcap", str(mcap)])
        == 0
    )
    ((_, grid),) = list(_messages(mcap, "/robopercept/map", ("nav_msgs/msg/OccupancyGrid",)))
    assert grid.info.width * grid.info.height == len(grid.data) > 1000
    assert set(np.unique(grid.data)) <= {-1, 0, 100} and (grid.data == 100).sum() > 100
    # the run's scans in base_link (the estimate's TF places them), no return as +inf
    log = laserlog_from_simulated(tmp_path / "m" / "sim")
    scans = list(_messages(mcap, "/robopercept/scan", ("sensor_msgs/msg/LaserScan",)))
    assert len(scans) == len(log)
    np.testing.assert_allclose([t for t, _ in scans], log.stamps, atol=1e-9)
    _, m0 = scans[0]
    assert m0.header.frame_id == "base_link" and m0.range_max == pytest.approx(log.max_range)
    beams = m0.angle_min + m0.angle_increment * np.arange(len(m0.ranges))
    np.testing.assert_allclose(beams, log.angles, atol=1e-6)
    hit = log.ranges[0] < log.max_range
    np.testing.assert_allclose(m0.ranges[hit], log.ranges[0][hit], rtol=1e-6)  # float32
    assert np.isposinf(m0.ranges[~hit]).all()
    tm = tmp_path / "track.mcap"
    assert (
        main(
            [
                "track",
                "--frame-every",
                "0",
                "--quiet",
                "--out",
                str(tmp_path / "t"),
                "--mcap",
                str(tm),
            ]
        )
        == 0
    )
    rows = len((tmp_path / "t" / "tracks.txt").read_text().splitlines())
    assert bag_topics(tm)["/robopercept/tracks"] == ("visualization_msgs/msg/ImageMarker", rows)


def test_an_existing_mcap_is_refused_before_the_run(tmp_path: Path, capsys) -> None:
    mcap = tmp_path / "x.mcap"
    mcap.write_text("mine")
    assert main(["slam", "--steps", "20", "--out", str(tmp_path / "s"), "--mcap", str(mcap)]) == 2
    assert "exists" in capsys.readouterr().err and mcap.read_text() == "mine"
    assert not (tmp_path / "s").exists()
