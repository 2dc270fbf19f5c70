"""ROS bags in and out: a simulated run written to ROS 2 bags (MCAP and sqlite3) and a ROS 1
bag reads back equal; `robopercept track BAG --topic` gives the same tracks as the same frames
from a folder; missing topics, wrong types, bad encodings and damaged bags are named."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags")

from robopercept.camera import PinholeCamera
from robopercept.errors import DatasetFormatError, InvalidInputError
from robopercept.io.rosbag import (
    BagScans,
    BagStreams,
    bag_odometry,
    bag_scans,
    bag_tf,
    bag_topics,
    write_bag,
)
from robopercept.io.video import open_source
from robopercept.types import Trajectory


@pytest.fixture(scope="module")
def streams() -> BagStreams:
    from robopercept.pipelines.tracking import crossing_source

    src = crossing_source(seed=1)
    images = [(fr.stamp, fr.image) for fr, _ in zip(src, range(30), strict=False)]
    rng = np.random.default_rng(0)
    t = np.arange(40) * 0.05
    odo = Trajectory(
        t, np.column_stack([np.cumsum(rng.uniform(0, 0.05, 40)), np.sin(t), np.linspace(-3, 3, 40)])
    )
    scans = BagScans(
        t[:20], rng.uniform(0.2, 8.0, (20, 90)), np.linspace(-np.pi / 2, np.pi / 2, 90), 10.0
    )
    scans.ranges[3, 7] = np.nan  # no return
    return BagStreams(images=images, camera=src.camera, odometry=odo, scans=scans)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_run_written_to_a_ros2_bag_reads_back_equal(
    tmp_path: Path, streams: BagStreams, storage: str
) -> None:
    bag = write_bag(tmp_path / "run", streams, storage=storage)
    topics = bag_topics(bag)
    assert topics["/camera/image_raw"] == ("sensor_msgs/msg/Image", 30)
    assert topics["/odom"][1] == 40 and topics["/scan"][1] == 20 and topics["/tf"][1] == 40
    src = open_source(bag)  # one image topic: no --topic needed
    frames = list(src)
    assert len(frames) == 30 and src.bad_frames == 0
    for fr, (t, img) in zip(frames, streams.images, strict=True):
        assert np.array_equal(fr.image, img) and fr.stamp == pytest.approx(t, abs=1e-9)
    cam = src.camera
    assert isinstance(cam, PinholeCamera) and np.allclose(cam.K, streams.camera.K)
    assert src.frame_rate == pytest.approx(25.0)
    o = bag_odometry(bag, "/odom")
    assert np.allclose(o.stamp, streams.odometry.stamp, atol=1e-9)
    d = o.poses - streams.odometry.poses
    d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d).max() < 1e-9
    s = bag_scans(bag, "/scan")
    assert np.allclose(s.ranges, streams.scans.ranges, atol=1e-5, equal_nan=True)
    assert np.isnan(s.ranges[3, 7]) and np.allclose(s.angles, streams.scans.angles, atol=1e-6)
    tf = bag_tf(bag, "odom", "base_link")
    assert np.allclose(tf.poses[:, :2], streams.odometry.poses[:, :2])


def test_track_on_a_bag_equals_track_on_the_same_frames(
    tmp_path: Path, streams: BagStreams
) -> None:
    from robopercept.cli.main import main

    bag = write_bag(tmp_path / "run", streams)
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, (_, img) in enumerate(streams.images, 1):
        cv2.imwrite(str(folder / f"frame_{k:04d}.png"), img)
    common = ["--detector", "blobs", "--frame-every", "0", "--quiet"]
    assert (
        main(
            [
                "track",
                str(bag),
                "--topic",
                "/camera/image_raw",
                *common,
                "--out",
                str(tmp_path / "a"),
            ]
        )
        == 0
    )
    assert main(["track", str(folder), *common, "--out", str(tmp_path / "b")]) == 0
    ta, tb = ((tmp_path / d / "tracks.txt").read_text() for d in "ab")
    assert ta == tb and len(ta.splitlines()) > 60
    ma, mb = (json.loads((tmp_path / d / "metrics.json").read_text()) for d in "ab")
    assert ma["tracks"] == mb["tracks"] and ma["frames"] == 30


def test_a_ros1_bag_is_read(tmp_path: Path, streams: BagStreams) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    p = tmp_path / "run.bag"
    with Writer(p) as w:
        c = w.add_connection("/cam/image", "sensor_msgs/msg/Image", typestore=ts)
        for k, (t, img) in enumerate(streams.images[:5]):
            rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
            h = T["std_msgs/msg/Header"](
                seq=k,
                stamp=T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int((t % 1) * 1e9)),
                frame_id="cam",
            )
            msg = T["sensor_msgs/msg/Image"](
                header=h,
                height=img.shape[0],
                width=img.shape[1],
                encoding="rgb8",
                is_bigendian=0,
                step=img.shape[1] * 3,
                data=rgb.reshape(-1),
            )
            w.write(c, int(t * 1e9) + 1, ts.serialize_ros1(msg, "sensor_msgs/msg/Image"))
    frames = list(open_source(p, topic="/cam/image"))
    assert len(frames) == 5 and all(
        np.array_equal(f.image, i) for f, (_, i) in zip(frames, streams.images, strict=False)
    )


def test_bag_errors_name_what_is_missing(tmp_path: Path, streams: BagStreams) -> None:
    bag = write_bag(tmp_path / "run", streams)
    with pytest.raises(
        InvalidInputError, match=r"no topic '/front/image'; the bag has: /camera/camera_info"
    ):
        open_source(bag, topic="/front/image")
    with pytest.raises(
        InvalidInputError, match="/odom' is nav_msgs/msg/Odometry, not an image topic"
    ):
        open_source(bag, topic="/odom")
    with pytest.raises(
        InvalidInputError, match=r"'/scan' is sensor_msgs/msg/LaserScan, expected nav_msgs"
    ):
        bag_odometry(bag, "/scan")
    with pytest.raises(InvalidInputError, match="no odom -> map transform"):
        bag_tf(bag, "odom", "map")
    with pytest.raises(InvalidInputError, match="exists; a bag is never overwritten"):
        write_bag(bag, streams)
    b2 = write_bag(tmp_path / "two", BagStreams(images=streams.images[:2]))
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    with pytest.raises(DatasetFormatError, match=r"broken.bag: cannot open as a ROS bag"):
        open_source(broken, topic="/x")
    assert len(list(open_source(b2))) == 2


def test_an_unsupported_encoding_is_a_named_bad_frame(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    p = tmp_path / "yuv"
    with Writer(p, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/cam", "sensor_msgs/msg/Image", typestore=ts)
        for k, enc in enumerate(["yuv422", "mono8"]):
            h = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="c"
            )
            msg = T["sensor_msgs/msg/Image"](
                header=h,
                height=4,
                width=6,
                encoding=enc,
                is_bigendian=0,
                step=12 if enc == "yuv422" else 6,
                data=np.zeros(48 if enc == "yuv422" else 24, np.uint8),
            )
            w.write(c, k * 10**9, ts.serialize_cdr(msg, "sensor_msgs/msg/Image"))
    src = open_source(p)
    frames = list(src)
    assert len(frames) == 1 and frames[0].image.shape == (4, 6)
    assert src.bad_frames == 1 and "unsupported encoding 'yuv422'" in src.bad[0][1]


@pytest.fixture(scope="module")
def laser_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """One simulated laser run as a CARMEN log and as a ROS 2 bag (the same numbers: ranges at
    CARMEN's 1 cm, poses at 1e-6)."""
    from robopercept.io.carmen import beam_angles, write_carmen
    from robopercept.io.datasets.simulated import laserlog_from_simulated
    from robopercept.io.rosbag import streams_from_laser_log
    from robopercept.sim.run import SimConfig, simulate

    d = tmp_path_factory.mktemp("laser")
    simulate("office", d / "sim", steps=300, seed=3, config=SimConfig(image_every=0, pinhole=False))
    log = laserlog_from_simulated(d / "sim")
    # FLASER lines imply the SICK fan (180 beams: -90 deg in 1-degree steps); the simulated
    # scan's front half sits half a degree off it: the bag gets the same angles as the log
    front = (log.angles >= -np.pi / 2) & (log.angles < np.pi / 2)
    log.ranges = log.ranges[:, front]
    log.angles = beam_angles(int(front.sum()))
    log.stamps = np.round(log.stamps, 6)
    log.ranges = np.round(log.ranges.astype(np.float64), 2).astype(np.float32)
    log.odom_poses = np.round(log.odom_poses, 6)
    log.laser_poses = log.odom_poses.copy()  # a bag has odometry only
    carmen = write_carmen(d / "run.log", log)
    bag = write_bag(d / "run_bag", streams_from_laser_log(log))
    return carmen, bag


def test_map_and_localize_on_a_bag_match_the_native_log(
    tmp_path: Path, laser_run: tuple[Path, Path]
) -> None:
    from robopercept.cli.main import main

    carmen, bag = laser_run
    res = {}
    for name, src in (("carmen", carmen), ("bag", bag)):
        out = tmp_path / f"map_{name}"
        assert main(["map", str(src), "--method", "graph", "--quiet", "--out", str(out)]) == 0
        loc = tmp_path / f"loc_{name}"
        assert (
            main(
                [
                    "localize",
                    str(src),
                    "--map",
                    str(tmp_path / "map_carmen" / "map.yaml"),
                    "--particles",
                    "300",
                    "--quiet",
                    "--out",
                    str(loc),
                ]
            )
            == 0
        )
        res[name] = (
            json.loads((out / "metrics.json").read_text()),
            json.loads((loc / "metrics.json").read_text()),
        )
    for k in ("scans", "scans_skipped", "map_cells", "nodes", "loop_closures"):
        assert res["bag"][0][k] == res["carmen"][0][k], k
    assert res["bag"][1]["scans"] == res["carmen"][1]["scans"] == 300
    sd = res["bag"][1]["position_sd_median_m"], res["carmen"][1]["position_sd_median_m"]
    assert abs(sd[0] - sd[1]) < 0.3 * sd[1], sd
    # the bag carries the log's numbers (LaserScan angles are float32: 7e-8 rad); graph SLAM
    # amplifies that to centimetres over 300 scans (measured 6 cm), so compare loosely
    a, b = (np.loadtxt(tmp_path / f"map_{n}" / "trajectory.tum") for n in ("carmen", "bag"))
    assert a.shape == b.shape and np.abs(a[:, 1:3] - b[:, 1:3]).max() < 0.15


def test_a_bag_laser_log_carries_the_native_numbers(laser_run: tuple[Path, Path]) -> None:
    from robopercept.io.carmen import read_carmen
    from robopercept.io.rosbag import laserlog_from_bag

    carmen, bag = laser_run
    a, b = read_carmen(carmen), laserlog_from_bag(bag)
    assert len(a) == len(b) == 300 and a.max_range == b.max_range
    assert np.abs(a.stamps - b.stamps).max() < 1e-9 and np.array_equal(a.ranges, b.ranges)
    assert np.abs(a.odom_poses - b.odom_poses).max() < 1e-9
    assert np.abs(a.angles - b.angles).max() < 1e-7  # float32 angle_min / angle_increment


def test_drone_on_a_bag_topic_equals_drone_on_the_same_frames(tmp_path: Path, capsys) -> None:
    """`--topic` on the image pipelines (drone here; jenga alike) picks the bag's image topic;
    the window detections equal those on a folder of the same rendered facade frames."""
    from robopercept.cli.main import main
    from robopercept.pipelines.drone import simulated_flyby

    _, sim = simulated_flyby(4, seed=0)
    images = [(0.1 * k, f.frame.image) for k, f in enumerate(sim)]
    bag = write_bag(tmp_path / "run", BagStreams(images=images))
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, (_, img) in enumerate(images, 1):
        cv2.imwrite(str(folder / f"frame_{k:04d}.png"), img)
    common = ["--person", "none", "--quiet"]
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["drone", str(bag), "--topic", "/camera/image_raw", *common, "--out", str(a)]) == 0
    assert main(["drone", str(folder), *common, "--out", str(b)]) == 0
    rows = [
        [json.loads(line)["windows"] for line in (d / "detections.jsonl").read_text().splitlines()]
        for d in (a, b)
    ]
    assert len(rows[0]) == 4 and rows[0] == rows[1] and sum(map(len, rows[0])) >= 4
    assert main(["drone", str(folder), "--topic", "/x", *common, "--out", str(tmp_path / "c")]) == 2
    assert "must be a ROS bag" in capsys.readouterr().err
