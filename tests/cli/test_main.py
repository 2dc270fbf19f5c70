import json
import subprocess
import sys

import cv2
import numpy as np
import yaml
from tests.conftest import need_dataset

from robopercept.calib import render_board_views
from robopercept.cli.main import main


def test_help_and_info(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "calibrate" in out and "demo" in out and "info" in out
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert (
        "robopercept" in out and "[dnn] onnxruntime" in out and "opencv contrib modules: ok" in out
    )


def test_calibrate_real_images(tmp_path, capsys):
    d = need_dataset("opencv_chessboard")
    out = tmp_path / "cal"
    assert (
        main(["calibrate", str(d), "--board", "9x6", "--square", "1", "--out", str(out), "--quiet"])
        == 0
    )
    m = json.loads((out / "metrics.json").read_text())
    for k in (
        "rms_px",
        "fx",
        "fy",
        "cx",
        "cy",
        "k1",
        "k2",
        "p1",
        "p2",
        "k3",
        "views_used",
        "views_rejected",
    ):
        assert isinstance(m[k], (int, float)), k
    assert m["views_used"] == 13 and m["rms_px"] < 0.45
    assert m["meta"]["board"] == "9x6"
    cam = yaml.safe_load((out / "camera.yaml").read_text())
    assert abs(cam["camera_matrix"]["data"][0] - 536) < 5.4
    for f in ("reprojection_errors.png", "coverage.png", "undistorted.png", "report.html"):
        assert (out / f).stat().st_size > 1000
    assert capsys.readouterr().out.strip().endswith("report.html")


def test_calibrate_errors_exit_2(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["calibrate", str(empty), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert (
        err.count("\n") == 1
        and "empty: directory contains no images" in err
        and "Traceback" not in err
    )
    grey = tmp_path / "grey"
    grey.mkdir()
    for i in range(3):
        cv2.imwrite(str(grey / f"g{i}.png"), np.full((100, 100), 100, np.uint8))
    assert main(["calibrate", str(grey), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "g0.png: board 9x6 not found" in err and err.count("\n") == 1
    assert main(["calibrate", "--board", "9by6"]) == 2
    assert "COLSxROWS" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # nothing written on failure


def test_wrong_board_size(tmp_path, capsys):
    v = render_board_views(4, seed=3)
    d = tmp_path / "imgs"
    d.mkdir()
    for name, im in zip(v.names, v.images, strict=True):
        cv2.imwrite(str(d / name), im)
    assert main(["calibrate", str(d), "--board", "8x6", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "board 8x6 not found" in err and "--board" in err


def test_console_script_runs():
    r = subprocess.run(
        [sys.executable, "-m", "robopercept", "calibrate", "/nonexistent/dir"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.startswith("error: /nonexistent/dir: no such file")
