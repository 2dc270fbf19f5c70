"""Every script in ``examples/`` runs as a user would run it (a fresh working directory, the
embedded default data) and prints what its docstring promises, so the examples never rot."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from tests.conftest import data_root

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _run(name: str, *args: str, cwd: Path) -> str:
    env = {**os.environ, "ROBOPERCEPT_DATA": str(data_root()), "OPENBLAS_NUM_THREADS": "1"}
    p = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def test_every_example_has_a_test() -> None:
    names = {p.name for p in EXAMPLES.glob("*.py")}
    tested = set(re.findall(r'_run\(\s*"([a-z_]+\.py)"', Path(__file__).read_text()))
    assert names == tested, names ^ tested


def test_calibrate_my_camera(tmp_path: Path) -> None:
    out = _run("calibrate_my_camera.py", cwd=tmp_path)
    err = re.search(r"error ([\d.]+) / ([\d.]+) px", out)
    assert err and max(float(err.group(1)), float(err.group(2))) < 1.0, out
    assert (tmp_path / "camera.yaml").is_file()


def test_track_objects_in_my_video(tmp_path: Path) -> None:
    out = _run("track_objects_in_my_video.py", cwd=tmp_path)
    mota = re.search(r"MOTA ([\d.]+)", out)
    assert mota and float(mota.group(1)) > 0.9, out
    assert (tmp_path / "tracks.txt").stat().st_size > 1000


def test_convert_my_kitti_labels(tmp_path: Path) -> None:
    if not (data_root() / "kitti_labels").is_dir():
        pytest.skip("kitti_labels not in $ROBOPERCEPT_DATA")
    out = _run("convert_my_kitti_labels.py", "--out", "y", cwd=tmp_path)
    assert "'vehicle': 70" in out and "'person': 12" in out, out
    assert len(list((tmp_path / "y" / "labels").glob("*.txt"))) == 30
    assert list((tmp_path / "y").glob("check_*.png"))


def test_localize_my_robot(tmp_path: Path) -> None:
    out = _run("localize_my_robot.py", "--steps", "150", cwd=tmp_path)
    m = re.search(r"ATE ([\d.]+) m \(dead reckoning ([\d.]+) m\)", out)
    assert m and float(m.group(1)) < 0.5 * float(m.group(2)), out


def test_measure_windows_on_a_facade(tmp_path: Path) -> None:
    out = _run("measure_windows_on_a_facade.py", "--frames", "6", cwd=tmp_path)
    rows = re.findall(r"areas \[([^\]]*)\] m2 \(true windows \[([^\]]*)\] m2\)", out)
    found = [
        (sorted(map(float, a.split(","))), sorted(map(float, t.split(","))))
        for a, t in rows
        if a and t and len(a.split(",")) == len(t.split(","))
    ]
    assert len(found) >= 3, out
    for est, true in found:  # each window's area within 15 % of the truth
        assert all(abs(e - t) <= 0.15 * t for e, t in zip(est, true, strict=True)), (est, true)
