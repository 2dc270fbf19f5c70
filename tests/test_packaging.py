"""Packaging: ``pip install 'robopercept[all]'`` resolves without any ``opencv-python`` build
that would replace the contrib ``cv2`` (HOG, Haar, bgsegm, omnidir), and ``all`` holds every
user-facing extra. Resolved by pip itself (``--dry-run --ignore-installed``: as into a fresh
environment, from the package index, nothing installed)."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the one OpenCV distribution we want; the others ship a cv2 without the contrib modules
# (or with a GUI build) and overwrite ours
OPENCV_OK = "opencv-contrib-python-headless"


def test_all_extra_holds_every_user_facing_extra() -> None:
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    (spec,) = extras["all"]
    inside = set(spec.split("[", 1)[1].rstrip("]").split(","))
    assert inside == set(extras) - {"all", "dev", "fuzz"}, inside


def test_all_extra_pulls_no_opencv_python(tmp_path: Path) -> None:
    report = tmp_path / "report.json"
    cmd = [sys.executable, "-m", "pip", "install", "--quiet", "--dry-run", "--ignore-installed"]
    cmd += ["--report", str(report), f"{ROOT}[all]"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    names = {i["metadata"]["name"].lower() for i in json.loads(report.read_text())["install"]}
    assert "robopercept" in names and OPENCV_OK in names
    assert {n for n in names if n.startswith("opencv")} == {OPENCV_OK}, sorted(names)
    # the extras' own heavy dependencies are what they say
    assert {"onnxruntime", "torch", "rosbags", "rerun-sdk", "mkdocs"} <= names
