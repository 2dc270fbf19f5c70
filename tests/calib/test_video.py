"""Calibration from a recording: board views scanned, the most different ones chosen."""

import json

import cv2
import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.calib import calibrate_chessboard, render_board_views
from robopercept.calib.synthetic import board_object_points
from robopercept.calib.video import board_view_params, calibrate_video, select_views
from robopercept.cli.main import main
from robopercept.core.errors import CalibrationError, InvalidInputError
from robopercept.io.video import ImageSource
from robopercept.types import Frame

pytest.importorskip("rosbags")
from robopercept.io.rosbag import BagStreams, write_bag


def _recording(images, repeats, blank_every=True, seed=0):
    """A recording that holds each view ``repeats`` times (fresh sensor noise each) and a frame
    without the board after each view; frame ids name the view they show (-1: none)."""
    rng = np.random.default_rng(seed)
    frames = []
    for i, im in enumerate(images):
        for _ in range(repeats):
            noisy = np.clip(im + rng.normal(0, 2.0, im.shape), 0, 255).astype(np.uint8)
            frames.append((i, noisy))
        if blank_every:
            frames.append((-1, np.full_like(im, 110)))

    def gen():
        for k, (i, im) in enumerate(frames, 1):
            yield Frame(im, k / 30.0, f"f{k:04d}_view{i}", None, k)

    return ImageSource.from_frames("recording", gen, len(frames), 30.0)


def test_view_params_of_known_boards():
    size = (640, 480)
    g = board_object_points((9, 6), 20.0)[:, :2]  # 160 x 100 px board of 20 px squares
    centred = g - g.mean(axis=0) + np.array([320.0, 240.0])
    x, y, s, skew = board_view_params(centred, (9, 6), size)
    assert x == pytest.approx(0.5) and y == pytest.approx(0.5) and skew == pytest.approx(0.0)
    assert s == pytest.approx(np.sqrt(160 * 100 / (640 * 480)))
    left_top = g + np.array([0.0, 0.0])
    p = board_view_params(np.stack([left_top, centred]), (9, 6), size)
    assert p.shape == (2, 4) and p[0, 0] < 0.1 and p[0, 1] < 0.1
    # a shear of the board shows as skew
    sheared = centred + np.outer(centred[:, 1] - 240.0, [0.5, 0.0])
    assert board_view_params(sheared, (9, 6), size)[3] > 0.5
    with pytest.raises(InvalidInputError, match=r"\(N, 54, 2\)"):
        board_view_params(np.zeros((3, 40, 2)), (9, 6), size)


def test_select_views_takes_no_view_twice_and_stops_at_repeats():
    rng = np.random.default_rng(0)
    distinct = rng.uniform(0, 1, (12, 4))
    repeated = np.repeat(distinct, 5, axis=0) + rng.normal(0, 1e-4, (60, 4))
    k = select_views(repeated, 10)
    assert k[0] == 0 and len(k) == 10
    assert len({int(i) // 5 for i in k}) == 10  # ten different views
    # asking for more than there is: every distinct view once, then the repeats end it
    k = select_views(repeated, 40)
    assert sorted({int(i) // 5 for i in k}) == list(range(12)) and len(k) == 12
    assert len(select_views(np.zeros((0, 4)), 5)) == 0
    with pytest.raises(InvalidInputError, match="max_views"):
        select_views(distinct, 0)
    with pytest.raises(InvalidInputError, match="params"):
        select_views(np.zeros(4), 3)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recording_recovers_truth_from_different_views(seed):
    views = render_board_views(12, seed=seed)
    src = _recording(views.images, repeats=5, seed=seed)  # 72 frames
    res, preview = calibrate_video(src, (9, 6), 0.025, max_views=10)
    assert len(res.detections) == 72
    shown = [int(n.split("_view")[1]) for n in res.used]
    assert len(shown) == 10 and len(set(shown)) == 10  # no view fed to the solver twice
    assert len([r for r in res.rejected if "not found" in r[1]]) == 12  # the blank frames
    t = views.camera
    # measured seeds 0-2 (10 of 12 views): fx, fy within 0.07 %, centre within 0.71 px (all 12
    # photos as a folder: 0.05 %, 0.61 px)
    assert abs(res.camera.fx - t.fx) / t.fx < 0.003
    assert abs(res.camera.fy - t.fy) / t.fy < 0.003
    assert abs(res.camera.cx - t.cx) < 2 and abs(res.camera.cy - t.cy) < 2
    assert res.rms_px < 0.35 and res.ok, res.reason
    assert preview is not None and preview.shape == (480, 640)


def test_frames_scanned_are_strided_and_capped():
    views = render_board_views(4, seed=3)
    src = _recording(views.images, repeats=10, blank_every=False)  # 40 frames
    res, _ = calibrate_video(src, (9, 6), 0.025, max_frames=8, max_views=4)
    ids = [d.name for d in res.detections]
    assert len(ids) == 8  # every 5th frame: two of each view
    assert ids == [f"f{k:04d}_view{(k - 1) // 10}" for k in range(1, 41, 5)]
    assert sorted(int(n.split("_view")[1]) for n in res.used) == [0, 1, 2, 3]


def test_recording_without_enough_boards_names_the_source():
    blank = [np.full((480, 640), 100, np.uint8)] * 3
    src = _recording(blank, repeats=1, blank_every=False)
    with pytest.raises(CalibrationError, match=r"recording: the 9x6 board was found in 0 of 3"):
        calibrate_video(src, (9, 6))
    with pytest.raises(InvalidInputError, match="max_views"):
        calibrate_video(src, (9, 6), max_views=2)


@pytest.fixture(scope="module")
def real_recordings(tmp_path_factory):
    """OpenCV's 13 left*.jpg as a bag and an MJPG video: each view 3 times, a blank after it."""
    d = need_dataset("opencv_chessboard")
    files = sorted(d.glob("left*.jpg"))
    frames = []
    for f in files:
        im = cv2.imread(str(f))
        frames += [im] * 3 + [np.full_like(im, 90)]
    root = tmp_path_factory.mktemp("recordings")
    bag = write_bag(
        root / "board_bag", BagStreams(images=[(k / 10, im) for k, im in enumerate(frames)])
    )
    video = root / "board.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 480))
    for im in frames:
        w.write(im)
    w.release()
    return d, bag, video


def test_real_board_recordings_equal_the_photos(real_recordings):
    d, bag, video = real_recordings
    ref = calibrate_chessboard(d, (9, 6))
    res, _ = calibrate_video(bag, (9, 6))
    assert len(res.used) == 13 and len(res.rejected) == 13
    # the bag holds the photos' pixels: the same corners, the same camera (views in another order)
    np.testing.assert_allclose(res.camera.intrinsics, ref.camera.intrinsics, rtol=0, atol=1e-6)
    # MJPG re-compresses the frames: measured 0.07 px off in fx, 0.03 px in the centre
    vid, _ = calibrate_video(video, (9, 6))
    assert len(vid.used) == 13
    np.testing.assert_allclose(vid.camera.intrinsics[:4], ref.camera.intrinsics[:4], atol=0.5)


def test_cli_calibrates_a_bag_topic_and_a_video(real_recordings, tmp_path, capsys):
    _, bag, video = real_recordings
    out = tmp_path / "bag"
    args = ["calibrate", str(bag), "--topic", "/camera/image_raw", "--square", "1"]
    assert main([*args, "--max-views", "6", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["views_used"] == 6 and m["meta"]["frames_scanned"] == 52
    assert abs(m["fx"] - 536) / 536 < 0.02
    printed = capsys.readouterr().out
    assert "... and 3 more (metrics.json lists all)" in printed  # 13 blanks, 10 listed
    assert len(m["meta"]["views_rejected"]) == 13
    assert (out / "undistorted.png").stat().st_size > 1000
    out = tmp_path / "video"
    assert main(["calibrate", str(video), "--max-frames", "26", "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["meta"]["frames_scanned"] == 26 and m["views_used"] == 13  # every other frame
    # --topic with anything but one bag, and a topic the bag does not have
    assert main(["calibrate", str(bag), str(video), "--topic", "/x", "--out", str(out)]) == 2
    assert "give one ROS bag" in capsys.readouterr().err
    assert main(["calibrate", str(bag), "--topic", "/nope", "--out", str(tmp_path / "n")]) == 2
    assert "/camera/image_raw" in capsys.readouterr().err  # the topics it has are listed
