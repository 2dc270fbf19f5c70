"""`--rerun` on the pipelines: the recording re-opened with Rerun's reader and checked against the
run's own files (entity paths, row counts, timestamps, values)."""

from __future__ import annotations

import shutil
import sys
from datetime import timedelta
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("rerun")

from robopercept.cli.main import main
from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.io.datasets.simulated import laserlog_from_simulated
from robopercept.io.motchallenge import read_mot
from robopercept.io.tum import read_tum
from robopercept.pipelines.export import read_landmark_map
from robopercept.pipelines.export_rerun import export_rerun
from robopercept.pipelines.tracking import crossing_source


def _seconds(values: list) -> np.ndarray:
    return np.array([v / timedelta(seconds=1) for v in values])


def test_slam_recording_holds_the_trajectory_truth_and_the_map(tmp_path: Path, rrd_columns) -> None:
    out, rrd = tmp_path / "s", tmp_path / "slam.rrd"
    argv = ["slam", "--steps", "60", "--method", "ekf-slam", "--quiet", "--out", str(out)]
    assert main([*argv, "--rerun", str(rrd)]) == 0
    est = read_tum(out / "trajectory.tum")
    cols = rrd_columns(rrd)
    robot = cols["/world/estimate/robot"]
    assert len(robot["stamp"]) == len(est) == 60
    np.testing.assert_allclose(_seconds(robot["stamp"]), est.stamp, atol=1e-9)
    np.testing.assert_allclose(
        np.array(robot["Transform3D:translation"]).reshape(-1, 3), est.poses[:, :3], atol=1e-6
    )
    quat = np.array(robot["Transform3D:quaternion"]).reshape(-1, 4)
    np.testing.assert_allclose(np.abs(np.sum(quat * est.poses[:, 3:7], 1)), 1.0, atol=1e-6)
    assert len(cols["/world/estimate/path"]["LineStrips3D:strips"][0][0]) == 60
    table = read_landmark_map(out / "landmarks.csv")
    lm = cols["/world/landmarks"]
    assert sorted(lm["Points3D:class_ids"][0]) == sorted(table[:, 0].astype(int).tolist())
    half = np.array(cols["/world/landmarks/sigma2"]["Ellipsoids3D:half_sizes"][0])
    # 2-sigma half axes: the larger is twice the root of the covariance's larger eigenvalue
    cov = table[:, [3, 4, 4, 5]].reshape(-1, 2, 2)
    np.testing.assert_allclose(half[:, 0], 2 * np.sqrt(np.linalg.eigvalsh(cov)[:, 1]), rtol=1e-5)

    # the same run with its truth beside it (a user's own run directory)
    mine = tmp_path / "mine"
    mine.mkdir()
    shutil.copy(out / "trajectory.tum", mine)
    shutil.copy(out / "sim" / "groundtruth.tum", mine)
    counts = export_rerun(mine, tmp_path / "mine.rrd")
    truth = read_tum(mine / "groundtruth.tum")
    assert counts == {"poses": 60, "truth_poses": len(truth)}
    got = rrd_columns(tmp_path / "mine.rrd")["/world/truth/robot"]
    np.testing.assert_allclose(_seconds(got["stamp"]), truth.stamp, atol=1e-9)


def test_map_and_track_recordings(tmp_path: Path, rrd_columns) -> None:
    rrd = tmp_path / "map.rrd"
    argv = ["map", "--steps", "130", "--quiet", "--out", str(tmp_path / "m"), "--rerun", str(rrd)]
    assert main(argv) == 0
    cols = rrd_columns(rrd)
    img = np.array(cols["/map/occupancy"]["Image:buffer"][0], dtype=np.uint8)
    assert img.size > 1000 and set(np.unique(img)) <= {0, 128, 255} and (img == 0).sum() > 100
    # the map as it grew: after scans 64, 128 and 130 (the integration's batches of 64)
    built = cols["/map/building"]
    traj = read_tum(tmp_path / "m" / "trajectory.tum")
    np.testing.assert_allclose(_seconds(built["stamp"]), traj.stamp[[63, 127, 129]], atol=1e-9)
    maps = [
        cv2.imdecode(np.frombuffer(bytes(b[0]), np.uint8), cv2.IMREAD_UNCHANGED).ravel()
        for b in built["EncodedImage:blob"]
    ]
    known = [int((m != 128).sum()) for m in maps]
    assert known[0] < known[1] <= known[2]
    # the last is map.yaml's grid but where trajectory.tum's 9 decimals move a beam sample
    # across a cell edge (measured: 1 of 151,550 cells on a 200-scan run)
    assert np.mean(maps[-1] != img.ravel()) < 1e-4
    # the run's scans under the estimated pose: one row per scan at its stamp, returns only
    log = laserlog_from_simulated(tmp_path / "m" / "sim")
    scan = cols["/world/estimate/robot/scan"]
    np.testing.assert_allclose(_seconds(scan["stamp"]), log.stamps, atol=1e-9)
    hit = log.ranges < log.max_range
    assert [len(p) for p in scan["Points3D:positions"]] == hit.sum(axis=1).tolist()
    first = np.array(scan["Points3D:positions"][0])
    np.testing.assert_allclose(np.hypot(first[:, 0], first[:, 1]), log.ranges[0][hit[0]], rtol=1e-6)
    np.testing.assert_allclose(
        np.arctan2(first[:, 1], first[:, 0]), log.angles[hit[0]], atol=1e-5
    )  # the angles span less than +-pi here
    tr = tmp_path / "track.rrd"
    out = tmp_path / "t"
    argv = ["track", "--frame-every", "0", "--quiet", "--out", str(out), "--rerun", str(tr)]
    assert main(argv) == 0
    mot = read_mot(out / "tracks.txt")
    boxes = rrd_columns(tr)["/camera/tracks"]
    frames = np.unique(mot.frame)
    assert boxes["frame"] == frames.tolist()
    np.testing.assert_allclose(_seconds(boxes["stamp"]), (frames - 1) / 25.0, atol=1e-9)
    ids = [i for row in boxes["Boxes2D:class_ids"] for i in row]
    assert len(ids) == len(mot) and sorted(ids) == sorted(mot.id.astype(int).tolist())
    k = int(np.argmax(mot.frame == frames[0]))
    centre = (mot.xyxy[k, :2] + mot.xyxy[k, 2:]) / 2
    first = np.array(boxes["Boxes2D:centers"][0]).reshape(-1, 2)
    assert np.min(np.abs(first - centre).sum(1)) < 1e-3
    # the input frames under the boxes, on the same timelines
    image = rrd_columns(tr)["/camera/image"]
    src = crossing_source(0)
    assert image["frame"] == list(range(1, src.n_frames + 1))
    np.testing.assert_allclose(_seconds(image["stamp"]), np.arange(src.n_frames) / 25.0, atol=1e-9)
    jpg = np.frombuffer(bytes(image["EncodedImage:blob"][0][0]), np.uint8)
    got = cv2.imdecode(jpg, cv2.IMREAD_COLOR)
    frames = list(src)
    err = [np.abs(got.astype(int) - fr.image).mean() for fr in (frames[0], frames[-1])]
    assert got.shape == frames[0].image.shape and err[0] < 3.0 and err[0] < err[1]  # JPEG q85


def test_existing_targets_and_a_missing_extra_are_refused_before_the_run(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    rrd = tmp_path / "x.rrd"
    rrd.write_text("mine")
    assert main(["slam", "--steps", "20", "--out", str(tmp_path / "s"), "--rerun", str(rrd)]) == 2
    assert "exists" in capsys.readouterr().err and rrd.read_text() == "mine"
    assert not (tmp_path / "s").exists()
    with pytest.raises(InvalidInputError, match=r"nothing|no trajectory"):
        export_rerun(tmp_path, tmp_path / "empty.rrd")
    assert not (tmp_path / "empty.rrd").exists()
    monkeypatch.setitem(sys.modules, "rerun", None)  # as if robopercept[viz] were not installed
    target = tmp_path / "new.rrd"
    assert main(["slam", "--steps", "20", "--out", str(tmp_path / "s2"), "--rerun", str(target)])
    assert "robopercept[viz]" in capsys.readouterr().err
    assert not (tmp_path / "s2").exists() and not target.exists()


def test_an_estimate_with_repeated_stamps_is_exported(tmp_path: Path, rrd_columns) -> None:
    """A Trajectory may repeat a stamp (MRCLAM's odometry repeats times, and so does an
    estimate on it); read strictly, its own trajectory.tum could not be exported after the run."""
    run = tmp_path / "run"
    run.mkdir()
    rows = [(0.0, 0.0), (0.1, 0.1), (0.2, 0.2), (0.2, 0.2), (0.3, 0.25)]
    (run / "trajectory.tum").write_text("".join(f"{t:.9f} {x:.9f} 0 0 0 0 0 1\n" for t, x in rows))
    with pytest.raises(DatasetFormatError, match="timestamps must increase"):
        read_tum(run / "trajectory.tum")  # a user's file is still read strictly by default
    assert export_rerun(run, tmp_path / "r.rrd") == {"poses": 5}
    got = rrd_columns(tmp_path / "r.rrd")["/world/estimate/robot"]
    np.testing.assert_allclose(_seconds(got["stamp"]), [t for t, _ in rows], atol=1e-9)
    pytest.importorskip("rosbags")
    from robopercept.pipelines.export import export_mcap

    assert export_mcap(run, tmp_path / "r.mcap")["poses"] == 5


def test_long_inputs_are_strided(tmp_path: Path, rrd_columns) -> None:
    """A source that knows its length is logged at most ``max_frames`` times, evenly."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "tracks.txt").write_text("1,1,10,10,20,20,1,-1,-1,-1\n")
    src = crossing_source(0)  # 150 frames
    counts = export_rerun(run, tmp_path / "x.rrd", frames=src, max_frames=50)
    assert counts["images"] == 50
    assert rrd_columns(tmp_path / "x.rrd")["/camera/image"]["frame"] == list(range(1, 151, 3))
