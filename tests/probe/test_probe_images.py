"""Probe replay, areas "Calibration / images" (CAL, 18 cases), "Video" (VID, 3) and "Camera"
(CAM, 4) of the December 2026 bad-input report: each case's input again, with the verdict the
library must give now (refused in one line naming the problem, or a documented degradation)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from tests.probe._harness import Probe, api_clean, api_error, strict_json
from tests.probe.conftest import png_bomb

from robopercept.calib import calibrate_from_points
from robopercept.calib.synthetic import board_object_points


def _board_copy(board_dir: Path, dst: Path, n: int = 13) -> Path:
    dst.mkdir(parents=True)
    for p in sorted(board_dir.glob("left*.jpg"))[:n]:
        shutil.copy(p, dst / p.name)
    return dst


def _rejected(m: dict) -> dict[str, str]:
    return {os.path.basename(r["image"]): r["reason"] for r in m["meta"]["views_rejected"]}


def test_cal01_damaged_files_are_skipped_and_named(probe: Probe, board_dir: Path) -> None:
    d = _board_copy(board_dir, probe.path("imgs"))
    good = (d / "left01.jpg").read_bytes()
    (d / "cut.jpg").write_bytes(good[: len(good) // 3])
    (d / "empty.jpg").write_bytes(b"")
    (d / "garbage.png").write_bytes(os.urandom(3000))
    _, png = cv2.imencode(".png", cv2.imread(str(d / "left02.jpg")))
    crc = bytearray(png.tobytes())
    crc[29] ^= 0xFF  # the IHDR chunk's CRC
    (d / "badcrc.png").write_bytes(bytes(crc))
    m = probe.runs("calibrate", d, "--out", probe.path("o"), "--quiet")
    rej = _rejected(m)
    for name in ("cut.jpg", "empty.jpg", "garbage.png", "badcrc.png"):
        assert name in rej, (name, rej)
    assert m["views_used"] >= 11


def test_cal02_mixed_sizes_are_named(probe: Probe, board_dir: Path) -> None:
    d = _board_copy(board_dir, probe.path("imgs"))
    img = cv2.imread(str(d / "left03.jpg"))
    cv2.imwrite(str(d / "left03.jpg"), cv2.resize(img, (320, 240)))
    m = probe.runs("calibrate", d, "--out", probe.path("o"), "--quiet")
    assert "size" in _rejected(m)["left03.jpg"]


def test_cal03_png_bytes_named_jpg_are_read(probe: Probe, board_dir: Path) -> None:
    d = _board_copy(board_dir, probe.path("imgs"))
    _, png = cv2.imencode(".png", cv2.imread(str(d / "left04.jpg")))
    (d / "left04.jpg").write_bytes(png.tobytes())
    m = probe.runs("calibrate", d, "--out", probe.path("o"), "--quiet")
    assert "left04.jpg" not in _rejected(m) and m["views_used"] == 13


def test_cal04_16bit_and_rgba_pngs_calibrate_with_all_figures(
    probe: Probe, board_dir: Path
) -> None:
    d = probe.path("imgs")
    d.mkdir()
    for i, p in enumerate(sorted(board_dir.glob("left*.jpg"))):
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if i % 2:
            cv2.imwrite(str(d / f"v{i}.png"), g.astype(np.uint16) * 257)
        else:
            cv2.imwrite(str(d / f"v{i}.png"), cv2.cvtColor(g, cv2.COLOR_GRAY2BGRA))
    out = probe.path("o")
    m = probe.runs("calibrate", d, "--out", out, "--quiet")
    assert m["views_used"] == 13
    assert (out / "undistorted.png").stat().st_size > 1000


def test_cal05_no_board_tiny_empty_missing_are_refused(probe: Probe) -> None:
    grey = probe.path("grey")
    grey.mkdir()
    for i in range(3):
        cv2.imwrite(str(grey / f"g{i}.png"), np.full((120, 160), 90, np.uint8))
    probe.refused("calibrate", grey, "--out", probe.path("o"), names=["board 9x6 not found"])
    tiny = probe.path("tiny")
    tiny.mkdir()
    cv2.imwrite(str(tiny / "one.png"), np.zeros((1, 1), np.uint8))
    probe.refused("calibrate", tiny, "--out", probe.path("o"), names=["one.png"])
    empty = probe.path("empty")
    empty.mkdir()
    probe.refused("calibrate", empty, "--out", probe.path("o"), names=["no images"])
    probe.refused("calibrate", probe.path("nope"), "--out", probe.path("o"), names=["nope"])


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--board", "9by6"),
        ("--board", "0x6"),
        ("--board", "1x1"),
        ("--board", "-9x6"),
        ("--board", "9x6x3"),
        ("--square", "0"),
        ("--square", "-0.02"),
        ("--square", "nan"),
        ("--views", "0"),
        ("--views", "-3"),
    ],
)
def test_cal06_bad_board_square_views_are_refused(probe: Probe, option: str, value: str) -> None:
    probe.refused("calibrate", option, value, "--out", probe.path("o"), names=[option])


def test_cal07_identical_views_are_not_a_calibration(probe: Probe, board_dir: Path) -> None:
    d = probe.path("same")
    d.mkdir()
    for i in range(13):
        shutil.copy(board_dir / "left01.jpg", d / f"v{i:02d}.jpg")
    r = probe.run("calibrate", d, "--out", probe.path("o"), "--quiet")
    if r.rc == 0:  # documented degradation: a result that says it is not one
        assert strict_json(probe.path("o") / "metrics.json")["ok"] == 0
    else:
        assert r.rc == 2 and r.err.count("\n") == 1, r.err


def test_cal08_a_device_is_not_an_image(probe: Probe) -> None:
    probe.refused("calibrate", "/dev/zero", "--out", probe.path("o"), names=["/dev/zero"])


def test_cal09_broken_symlinks_are_named(probe: Probe, board_dir: Path) -> None:
    d = _board_copy(board_dir, probe.path("imgs"))
    os.symlink(probe.path("gone.jpg"), d / "dangling.jpg")
    r = probe.run("calibrate", d, "--out", probe.path("o"), "--quiet")
    if r.rc == 0:
        assert "dangling.jpg" in _rejected(strict_json(probe.path("o") / "metrics.json"))
    else:
        assert r.rc == 2 and "dangling.jpg" in r.err and r.err.count("\n") == 1
    probe.refused(
        "calibrate", probe.path("link.jpg"), "--out", probe.path("o2"), names=["link.jpg"]
    )


def _views(n: int = 8) -> tuple[np.ndarray, list[np.ndarray]]:
    from robopercept.calib import render_board_views

    v = render_board_views(n, seed=1)
    return board_object_points((9, 6), 0.025), [c.reshape(-1, 2) for c in v.corners]


def test_cal10_calibrate_from_points_bad_points(board_dir: Path) -> None:
    obj, img = _views()
    api_error(lambda: calibrate_from_points(obj[:, :2], img, (640, 480)), "object_points")
    api_error(lambda: calibrate_from_points(obj, [img[0][:10], *img[1:]], (640, 480)), "view")
    api_error(lambda: calibrate_from_points(obj, img[:1], (640, 480)), "view")
    api_error(lambda: calibrate_from_points(obj, img, (0, 480)), "size")


def test_cal11_corners_outside_the_declared_size() -> None:
    obj, img = _views()
    api_error(lambda: calibrate_from_points(obj, img, (64, 48)), "outside")


def test_cal12_a_nan_corner_is_named() -> None:
    obj, img = _views()
    img[2] = img[2].copy()
    img[2][5] = np.nan
    api_error(lambda: calibrate_from_points(obj, img, (640, 480)), "view[2]")


def test_cal13_a_png_claiming_10_gigapixels_is_skipped(probe: Probe, board_dir: Path) -> None:
    d = _board_copy(board_dir, probe.path("imgs"))
    (d / "h.png").write_bytes(png_bomb())
    m = probe.runs("calibrate", d, "--out", probe.path("o"), "--quiet")
    assert "h.png" in _rejected(m) and m["views_used"] == 13


def test_cal14_a_fifo_never_hangs(probe: Probe, board_dir: Path) -> None:
    os.mkfifo(probe.path("f.jpg"))
    out = probe.path("o")
    r = probe.sub("calibrate", probe.path("f.jpg"), board_dir, "--out", out, timeout=60)
    assert r.rc == 0, r.err  # documented: skipped and named, the batch goes on
    assert "not a regular file" in _rejected(strict_json(out / "metrics.json"))["f.jpg"]


def test_cal15_non_utf8_file_names_do_not_crash(probe: Probe, board_dir: Path) -> None:
    d = _board_copy(board_dir, probe.path("imgs"))
    os.rename(d / "left05.jpg", os.path.join(os.fsencode(d), b"left\xff05.jpg"))
    r = probe.sub("calibrate", d, "--out", probe.path("o"), "--quiet")
    assert r.rc == 0, r.err
    assert strict_json(probe.path("o") / "metrics.json")["views_used"] == 13
    frames = need_frames(probe.path("x"))
    os.rename(frames / "frame_0002.jpg", os.path.join(os.fsencode(frames), b"f\xff.jpg"))
    for cmd in ("track", "drone"):
        r = probe.sub(cmd, frames, "--out", probe.path(f"o_{cmd}"), "--quiet")
        assert r.rc in (0, 2) and "Traceback" not in r.err, (cmd, r.rc, r.err[-500:])


def need_frames(dst: Path, n: int = 3) -> Path:
    from tests.conftest import need_dataset

    src = need_dataset("pets2009_s3mf1") / "img"
    dst.mkdir()
    for p in sorted(src.glob("*.jpg"))[:n]:
        shutil.copy(p, dst / p.name)
    return dst


def test_cal16_unicode_and_spaces_in_paths(probe: Probe, board_dir: Path) -> None:
    d = _board_copy(board_dir, probe.path("vues de l'échiquier ü"))
    m = probe.runs("calibrate", d, "--out", probe.path("sortie ß x"), "--quiet")
    assert m["views_used"] == 13


def _image_functions() -> dict[str, object]:
    from robopercept.camera import PinholeCamera
    from robopercept.vision.background import BackgroundModel
    from robopercept.vision.blobs import find_blobs, split_touching
    from robopercept.vision.color import HsvRange, blur, hsv_mask, learn_hsv_range
    from robopercept.vision.locate import floor_contact_points

    cam = PinholeCamera(np.array([[300.0, 0, 32], [0, 300, 24], [0, 0, 1]]), size=(64, 48))
    bg = BackgroundModel()
    return {
        "blur": lambda a: blur(a),
        "hsv_mask": lambda a: hsv_mask(a, HsvRange(0, 10)),
        "learn_hsv_range": lambda a: learn_hsv_range(a, np.ones(np.shape(a)[:2], bool)),
        "find_blobs": lambda a: find_blobs(a),
        "split_touching": lambda a: split_touching(a),
        "BackgroundModel.apply": lambda a: bg.apply(a),
        "floor_contact_points": lambda a: floor_contact_points(a, cam, np.eye(4)),
        "cv_detect_board": lambda a: __import__(
            "robopercept.calib.chessboard", fromlist=["detect_board"]
        ).detect_board(a, (9, 6)),
        "edge_features": lambda a: __import__(
            "robopercept.ranging.features", fromlist=["edge_features"]
        ).edge_features(a),
    }


BAD_ARRAYS = {
    "None": None,
    "list": [[1, 2], [3, 4]],
    "empty": np.zeros((0, 0, 3), np.uint8),
    "1-D": np.zeros(10, np.uint8),
    "4-D": np.zeros((2, 4, 4, 3), np.uint8),
    "5 channels": np.zeros((8, 8, 5), np.uint8),
    "NaN float": np.full((8, 8, 3), np.nan, np.float32),
    "Inf float": np.full((8, 8, 3), np.inf),
    "complex": np.zeros((8, 8, 3), complex),
    "object": np.empty((8, 8, 3), object),
    "string": np.full((8, 8), "a"),
    "int64": np.full((8, 8, 3), 2**40, np.int64),
    "bool 3-channel": np.zeros((8, 8, 3), bool),
    "1x1": np.zeros((1, 1, 3), np.uint8),
}


@pytest.mark.parametrize("fn", list(_image_functions()))
def test_cal17_image_api_bad_arrays_get_named_errors(fn: str) -> None:
    f = _image_functions()[fn]
    for name, a in BAD_ARRAYS.items():
        try:
            api_clean(lambda f=f, a=a: f(a))
        except Exception as exc:
            raise AssertionError(f"{fn}({name}): {type(exc).__name__}: {exc}") from exc


def test_cal18_edge_features_1x1_and_hsvrange_tuple() -> None:
    from robopercept.ranging.features import edge_features
    from robopercept.vision.color import HsvRange

    api_error(lambda: edge_features(np.zeros((1, 1, 3), np.uint8)), "pano")
    api_error(lambda: HsvRange((0, 10), 20), "hue_lo")


# ---- Video -------------------------------------------------------------------------------


def _avi(path: Path, n: int = 30) -> Path:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (160, 120))
    rng = np.random.default_rng(0)
    for i in range(n):
        f = np.full((120, 160, 3), 60, np.uint8)
        cv2.rectangle(f, (10 + 3 * i, 30), (40 + 3 * i, 90), (0, 0, 255), -1)
        vw.write(np.clip(f + rng.integers(0, 9, f.shape), 0, 255).astype(np.uint8))
    vw.release()
    return path


def test_vid01_videos_that_are_not_videos_are_refused(probe: Probe) -> None:
    avi = _avi(probe.path("ok.avi")).read_bytes()
    probe.path("nomoov.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(200))
    probe.path("head.avi").write_bytes(avi[:600])
    probe.path("zero.mp4").write_bytes(b"")
    probe.path("text.avi").write_text("not a video\n")
    for name in ("nomoov.mp4", "head.avi", "zero.mp4", "text.avi"):
        probe.refused("track", probe.path(name), "--out", probe.path("o"), names=[name])


def test_vid02_a_truncated_video_is_flagged(probe: Probe) -> None:
    data = _avi(probe.path("full.avi")).read_bytes()
    probe.path("cut.avi").write_bytes(data[: len(data) // 2])
    m = probe.runs("track", probe.path("cut.avi"), "--out", probe.path("o"), "--quiet")
    assert m["frames"] < 30 and (m.get("bad_frames") or m.get("video_truncated")), m
    d = probe.runs("drone", probe.path("cut.avi"), "--distance", "5", "--out", probe.path("d"))
    assert d["frames"] < 30 or d.get("bad_frames"), d


def test_vid03_absent_camera_and_missing_path(probe: Probe) -> None:
    probe.refused("track", "7", "--out", probe.path("o"), names=["7"])
    probe.refused("track", probe.path("missing.mp4"), "--out", probe.path("o"), names=["missing"])


# ---- Camera ------------------------------------------------------------------------------

K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])


def test_cam01_bad_intrinsics_points_and_yaml_are_refused(tmp_path: Path) -> None:
    from robopercept.camera import PinholeCamera, load_camera

    bad_K = [np.eye(2), np.full((3, 3), np.nan), -K, np.zeros((3, 3)), "K"]
    for k in bad_K:
        api_error(lambda k=k: PinholeCamera(k), "K")
    for dist in ([np.nan] * 5, [0.1] * 9, "d"):
        api_error(lambda d=dist: PinholeCamera(K, d), "dist")
    for size in ((0, 480), (-640, 480), (640,), (np.nan, 480)):
        api_error(lambda s=size: PinholeCamera(K, size=s), "size")
    cam = PinholeCamera(K)
    for pts in (np.zeros((3, 4)), np.full((2, 3), np.nan), "p"):
        api_clean(lambda p=pts: cam.project(p))
        with pytest.raises(Exception) as ei:
            cam.project(pts)
        assert type(ei.value).__module__.startswith("robopercept"), ei.value
    yamls = {
        "syntax": "camera_matrix: [\n",
        "list": "- 1\n- 2\n",
        "no K": "image_width: 640\nimage_height: 480\n",
        "short K": "image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [1, 2]}\n",
        "text K": "image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: abc}\n",
        "no size": "camera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0, 1]}\n",
        "empty": "",
        "binary": "\x00\x01\x02",
        "bad model": "image_width: 640\nimage_height: 480\ndistortion_model: weird\ncamera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 500, 240, 0, 0, 1]}\n",
    }
    for name, text in yamls.items():
        p = tmp_path / f"{name.replace(' ', '_')}.yaml"
        p.write_text(text)
        api_error(lambda p=p: load_camera(p), p.name)


def test_cam02_points_behind_the_camera() -> None:
    from robopercept.camera import PinholeCamera

    cam = PinholeCamera(K)
    uv, valid = cam.project(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 2.0]]))
    assert valid.tolist() == [False, False, True] and np.isnan(uv[:2]).all()


def test_cam03_principal_point_outside_and_fractional_size() -> None:
    from robopercept.camera import PinholeCamera

    api_error(lambda: PinholeCamera(np.array([[500.0, 0, -5000], [0, 500, 99999], [0, 0, 1]])), "c")
    api_error(lambda: PinholeCamera(K, size=(640.5, 480)), "size")


def test_cam04_scaled_by_nan() -> None:
    from robopercept.camera import PinholeCamera

    for f in (np.nan, 0.0, -1.0, np.inf):
        api_error(lambda f=f: PinholeCamera(K).scaled(f), "factor")


def test_probe_runs_as_a_subprocess_without_crashing(probe: Probe) -> None:
    """Sanity of the harness: the subprocess entry point is the user's command."""
    r = subprocess.run(
        [sys.executable, "-m", "robopercept.cli", "--version"], capture_output=True, text=True
    )
    assert r.returncode == 0 and "robopercept" in r.stdout.lower()
