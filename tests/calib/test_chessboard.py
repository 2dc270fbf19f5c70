import shutil

import cv2
import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.calib import (
    board_object_points,
    calibrate_chessboard,
    calibrate_from_points,
    detect_board,
    parse_board,
    render_board,
    render_board_views,
)
from robopercept.core.errors import CalibrationError, InvalidInputError


@pytest.fixture(scope="module")
def views():
    return render_board_views(20, seed=0)


def test_real_opencv_left_images():
    d = need_dataset("opencv_chessboard")
    res = calibrate_chessboard(d, (9, 6))  # square = 1 unit, as in OpenCV's sample
    assert len(res.used) == 13 and not res.rejected
    assert res.rms_px < 0.45
    assert abs(res.camera.fx - 536) / 536 < 0.01
    assert abs(res.camera.fy - 536) / 536 < 0.01
    assert abs(res.camera.cx - 342.37) < 3 and abs(res.camera.cy - 235.54) < 3
    assert res.ok, res.reason
    assert all(s > 0 for s in res.std.values())


def test_rendered_views_recover_truth(views):
    res = calibrate_chessboard(views.images, (9, 6), 0.025, names=views.names)
    t = views.camera
    assert res.rms_px < 0.35
    assert abs(res.camera.fx - t.fx) / t.fx < 0.003
    assert abs(res.camera.fy - t.fy) / t.fy < 0.003
    assert abs(res.camera.cx - t.cx) < 2 and abs(res.camera.cy - t.cy) < 2
    # board poses are metric (square given in m)
    for T, Tt in zip(res.camera_T_board, views.camera_T_board, strict=True):
        assert np.linalg.norm(T.translation - Tt.translation) < 0.005
    # detected corners are within a fraction of a pixel of the truth
    e = np.concatenate(
        [
            np.linalg.norm(d.corners - c, axis=1)
            for d, c in zip(res.detections, views.corners, strict=True)
        ]
    )
    assert np.sqrt(np.mean(e**2)) < 0.15


def test_corner_noise_0p2_px(views):
    rng = np.random.default_rng(5)
    noisy = [c + rng.normal(0, 0.2, c.shape) for c in views.corners]
    res = calibrate_from_points(board_object_points((9, 6), 0.025), noisy, views.camera.size)
    t = views.camera
    assert res.rms_px < 0.35
    assert abs(res.camera.fx - t.fx) / t.fx < 0.003 and abs(res.camera.fy - t.fy) / t.fy < 0.003
    assert abs(res.camera.cx - t.cx) < 2 and abs(res.camera.cy - t.cy) < 2


def test_outlier_view_is_rejected(views):
    corners = [c.copy() for c in views.corners]
    rng = np.random.default_rng(0)
    corners = [c + rng.normal(0, 0.1, c.shape) for c in corners]
    corners[3] += rng.normal(0, 4.0, corners[3].shape)  # a view with mismatched corners
    res = calibrate_from_points(board_object_points((9, 6), 0.025), corners, views.camera.size)
    assert [n for n, _ in res.rejected] == ["view[3]"]
    assert "outlier" in res.rejected[0][1]
    assert abs(res.camera.fx - views.camera.fx) / views.camera.fx < 0.003


def test_blurry_view_rejected(views):
    T = views.camera_T_board[0]
    sharp = detect_board(views.images[0], (9, 6))
    blurry = detect_board(render_board(views.camera, T, (9, 6), 0.025, blur_sigma=4.0), (9, 6))
    assert sharp.found and sharp.sharpness_px < 3
    assert not blurry.found and "too blurry" in blurry.reason


def test_bad_inputs(tmp_path, views):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("x")
    with pytest.raises(InvalidInputError, match=r"empty: directory contains no images"):
        calibrate_chessboard(empty)
    with pytest.raises(InvalidInputError, match="no such file"):
        calibrate_chessboard(tmp_path / "nope")

    noboard = tmp_path / "noboard"
    noboard.mkdir()
    for i in range(3):
        cv2.imwrite(str(noboard / f"grey{i}.png"), np.full((480, 640), 120, np.uint8))
    with pytest.raises(
        CalibrationError, match=r"only 0 usable view.*grey0\.png: board 9x6 not found"
    ):
        calibrate_chessboard(noboard)

    two = tmp_path / "two"
    two.mkdir()
    for i in range(2):
        cv2.imwrite(str(two / f"v{i}.png"), views.images[i])
    with pytest.raises(CalibrationError, match=r"only 2 usable view.*need at least 3"):
        calibrate_chessboard(two)

    fake = tmp_path / "fake.png"
    fake.write_text("this is not a png")
    tiny = tmp_path / "tiny.png"
    cv2.imwrite(str(tiny), np.zeros((1, 1), np.uint8))
    with pytest.raises(
        CalibrationError,
        match=r"fake\.png: not a readable image.*tiny\.png: image is 1x1 px, too small",
    ):
        calibrate_chessboard([fake, tiny, two / "v0.png"])

    with pytest.raises(
        CalibrationError, match=r"is --board right.*image\[0\]: board 7x5 not found"
    ):
        calibrate_chessboard(views.images[:4], (7, 5))
    with pytest.raises(InvalidInputError, match="at least 3x3"):
        parse_board("2x6")
    with pytest.raises(InvalidInputError, match="COLSxROWS"):
        parse_board("9by6")
    bad = detect_board(np.zeros((480, 640), np.float32), (9, 6))
    assert not bad.found and "expected a uint8" in bad.reason
    with pytest.raises(InvalidInputError, match="square"):
        calibrate_chessboard(views.images, (9, 6), square=-1)


def test_mixed_sizes_and_unreadable_are_listed(tmp_path, views):
    d = tmp_path / "mix"
    d.mkdir()
    for i in range(4):
        cv2.imwrite(str(d / f"v{i}.png"), views.images[i])
    cv2.imwrite(str(d / "small.png"), cv2.resize(views.images[5], (320, 240)))
    (d / "broken.jpg").write_bytes(b"\xff\xd8garbage")
    res = calibrate_chessboard(d, (9, 6), 0.025)
    reasons = dict((p.split("/")[-1], r) for p, r in res.rejected)
    assert reasons["broken.jpg"].startswith("not a readable image (")
    assert "differs from the other views" in reasons["small.png"]
    assert len(res.used) == 4


def test_inputs_not_modified(tmp_path):
    d = need_dataset("opencv_chessboard")
    local = tmp_path / "in"
    shutil.copytree(d, local)
    before = {p.name: p.read_bytes() for p in local.iterdir()}
    calibrate_chessboard(local, (9, 6))
    assert {p.name: p.read_bytes() for p in local.iterdir()} == before


def test_hostile_image_files_are_rejected_with_a_reason(tmp_path, views):
    """Reliability D1 (non-UTF-8 name), D8 (a 69-byte PNG claiming 100000x100000 px), D9 (a
    FIFO), D12 (a truncated JPEG) and D18 (16-bit and RGBA PNGs) in a calibration folder."""
    import os

    d = tmp_path / "hostile"
    d.mkdir()
    for i in range(3):
        cv2.imwrite(str(d / f"v{i}.png"), views.images[i])
    deep = (views.images[3].astype(np.uint16) * 257).astype(np.uint16)
    cv2.imwrite(str(d / "v3_16bit.png"), deep)
    cv2.imwrite(str(d / "v4_rgba.png"), cv2.cvtColor(views.images[4], cv2.COLOR_GRAY2BGRA))
    _, buf = cv2.imencode(".png", views.images[5])
    with open(os.path.join(os.fsencode(d), b"v5_caf\xe9.png"), "wb") as fh:
        fh.write(buf.tobytes())

    from robopercept.testing.files import png_bomb

    (d / "bomb.png").write_bytes(png_bomb())
    os.mkfifo(d / "fifo.png")
    _, jpg = cv2.imencode(".jpg", views.images[6])
    (d / "cut.jpg").write_bytes(jpg.tobytes()[: len(jpg) // 3])
    res = calibrate_chessboard(d, (9, 6), 0.025)
    reasons = {os.path.basename(p): r for p, r in res.rejected}
    assert len(res.used) == 6, (res.used, reasons)  # 3 plain + 16-bit + RGBA + odd name
    assert "not a regular file" in reasons["fifo.png"]
    assert "truncated JPEG" in reasons["cut.jpg"]
    assert "not decodable" in reasons["bomb.png"] or "pixel limit" in reasons["bomb.png"]


def test_points_and_intrinsics_that_do_not_fit_the_image(views):
    """Reliability D17/D29: corners outside the declared image size, a NaN corner (named) and
    a principal point far outside the image are refused."""
    from robopercept.calib import calibrate_from_points
    from robopercept.calib.synthetic import board_object_points
    from robopercept.camera import PinholeCamera

    obj = board_object_points((9, 6), 0.025)
    pts = [c.copy() for c in views.corners[:5]]
    with pytest.raises(InvalidInputError, match=r"outside the 64x48 image_size"):
        calibrate_from_points(obj, pts, (64, 48))
    pts[2][7] = np.nan
    with pytest.raises(InvalidInputError, match=r"view\[2\]: image point 7 is not finite"):
        calibrate_from_points(obj, pts, (640, 480))
    with pytest.raises(InvalidInputError, match="principal point"):
        PinholeCamera([[500.0, 0, -5000], [0, 500.0, 99999], [0, 0, 1]], np.zeros(5), (640, 480))


def test_strong_distortion_high_resolution_and_blur():
    """Issue 14: 1280x960 views of an 11x8 board through a k1 = -0.4 lens, blurred by 2 px
    (edge width ~5.6 px on 50-60 px squares): every view is used (the old fixed 5 px limit
    rejected them all) and the focal length is within 0.5 %."""
    from robopercept.calib.synthetic import render_board_views
    from robopercept.camera import PinholeCamera

    cam = PinholeCamera(
        [[900.0, 0, 642], [0, 902.0, 478], [0, 0, 1]],
        (-0.4, 0.18, 0.0005, -0.0003, -0.04),
        (1280, 960),
    )
    v = render_board_views(12, camera=cam, board=(11, 8), square=0.03, seed=1, blur_sigma=2.0)
    res = calibrate_chessboard(v.images, (11, 8), 0.03, names=v.names)
    assert len(res.used) == 12 and not res.rejected, res.rejected
    assert min(d.sharpness_px for d in res.detections) > 5.0  # blurrier than the old limit
    assert (
        abs(res.camera.fx - cam.fx) / cam.fx < 0.005
        and abs(res.camera.fy - cam.fy) / cam.fy < 0.005
    )
    assert res.ok and res.status == "ok"


def test_views_that_do_not_constrain_the_lens_are_questionable(views):
    """Issue 14: a 3-view calibration is fitted but reported questionable, with the reasons."""
    res = calibrate_chessboard(views.images[:3], (9, 6), 0.025, names=views.names[:3])
    assert not res.ok and res.status == "questionable"
    assert "only 3 views" in res.reason
    from robopercept.calib import calibrate_from_points
    from robopercept.calib.synthetic import board_object_points

    # corners bunched in one corner of the image: the distortion is extrapolated elsewhere
    obj = board_object_points((9, 6), 0.025)
    small = [0.25 * c + 5.0 for c in views.corners[:8]]
    r = calibrate_from_points(obj, small, views.camera.size)
    assert not r.ok and "cover only" in r.reason
