"""``robopercept jenga``: rendered towers with truth, and a user's folder of real tower photos."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.camera.pinhole import PinholeCamera
from robopercept.cli.main import main
from robopercept.core.errors import InvalidInputError
from robopercept.io.cao import read_cao
from robopercept.io.tum import read_tum
from robopercept.pipelines.jenga import run_jenga

pytestmark = pytest.mark.xdist_group("jenga-pipeline")

#: the authors' intrinsics of the real photos (jenga_real/README.md), 2048 x 1536, no distortion
_REAL_K = [[968.813, 0.0, 1023.83], [0.0, 968.635, 775.975], [0.0, 0.0, 1.0]]


def test_simulated_towers_with_the_bundled_segmenter(tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime")
    run = run_jenga(out=tmp_path / "j", n_frames=1)
    m = run.metrics
    print({k: v for k, v in m.items() if k.startswith("truth")})
    # segmenter masks of dataset seed 900 (never trained on): measured levels right, 0.94 deg,
    # 1.6 mm, 0.82 of the visible blocks have a mask assigned their true level and slot
    assert m["frames_fitted"] == 1 and m["truth_levels_correct"] == 1.0
    assert m["truth_rot_deg_median"] <= 2.0 and m["truth_trans_mm_median"] <= 5.0
    assert m["truth_slots_correct"] >= 0.75
    out = tmp_path / "j"
    tower = json.loads((out / "tower.json").read_text())
    assert tower["levels"][0]["level"] == 1 and len(tower["levels"]) == tower["levels_found"]
    slot = next(s for lv in tower["levels"] for s in lv["slots"] if s["state"] == "present")
    assert {"present", "displaced_m", "colour_bgr", "polygon", "tower_T_block"} <= set(slot)
    assert slot["present"] is True and len(slot["polygon"]) >= 3
    cao = read_cao(out / "tower.cao")
    assert len(cao.points) >= 8 * 3  # the target and at least two neighbours
    traj = read_tum(out / "trajectory.tum")
    assert len(traj.stamp) == 1
    assert (out / "frames" / "tower_000.png").stat().st_size > 1000
    assert "levels" in run.report_path.read_text()


def test_cli_on_a_folder_of_real_tower_photos(tmp_path: Path) -> None:
    """A user's folder of photos and their camera.yaml, as the README shows it."""
    real = need_dataset("jenga_real")
    photos = tmp_path / "photos"
    photos.mkdir()
    for name in ("tower_floor_color.png", "tower_table_color.png"):
        shutil.copy(real / name, photos / name)
    PinholeCamera(_REAL_K, np.zeros(5), (2048, 1536)).save(tmp_path / "camera.yaml")
    out = tmp_path / "out"
    code = main(
        [
            "jenga", str(photos), "--camera", str(tmp_path / "camera.yaml"),
            "--detector", "colour-blocks", "--target", "6,1", "--out", str(out), "--quiet",
        ]
    )  # fmt: skip
    assert code == 0
    for name in ("tower_floor_color", "tower_table_color"):
        t = json.loads((out / "towers" / f"{name}.json").read_text())
        states = [s["state"] for lv in t["levels"] for s in lv["slots"]]
        # a 12-level tower, every block visible from both views: every level found and all
        # 36 blocks assigned a slot (measured: 36 / 36 on both photos)
        assert t["levels_found"] == 12 and states.count("present") == 36, name
        masks = [s.get("polygon") for lv in t["levels"] for s in lv["slots"]]
        assert all(p for p in masks)
    m = json.loads((out / "metrics.json").read_text())
    # the tower's pose from the CAD sizes reprojects onto the blocks' outlines (measured
    # 3.1 px median at 2048 px; the authors' intrinsics are marked "temp")
    assert m["outline_px_median"] <= 4.0
    assert (out / "tower.cao").is_file() and m["meta"]["target"] == [6, 1]
    assert (photos / "tower_floor_color.png").is_file()  # inputs untouched


def test_errors(tmp_path: Path) -> None:
    photo = tmp_path / "p.png"
    import cv2

    cv2.imwrite(str(photo), np.full((48, 64, 3), 128, np.uint8))
    with pytest.raises(InvalidInputError, match="needs --camera"):
        run_jenga(photo, out=tmp_path / "a")
    cam = PinholeCamera([[50, 0, 31.5], [0, 50, 23.5], [0, 0, 1]], np.zeros(5), (64, 48))
    with pytest.raises(InvalidInputError, match="target"):
        run_jenga(photo, out=tmp_path / "b", camera=cam, target=(0, 1), detector="colour-blocks")
    # a photo with no tower: the frame is reported as failed, not an exception or garbage
    run = run_jenga(photo, out=tmp_path / "c", camera=cam, detector="colour-blocks")
    assert run.metrics["frames_fitted"] == 0 and run.meta["failed"][0]["frame"] == "p.png"
    assert not (tmp_path / "c" / "tower.json").exists()
    assert main(["jenga", "--target", "x", "--out", str(tmp_path / "d")]) == 2


def test_a_tower_whose_base_is_out_of_the_frame_is_reported() -> None:
    """Seed 5 image 1 (the bottom two of 18 levels below the frame): tower.json says the base
    is not visible and the report says the level numbers are a guess."""
    from robopercept.pipelines.jenga import _report, tower_record
    from robopercept.pose.tower import fit_tower
    from robopercept.sim.datasets.jenga import render_jenga

    s = render_jenga(5, 1)
    fit = fit_tower(s.instance, s.camera)
    rec = tower_record(fit, s.image, s.instance, "tower_000")
    assert rec["base_visible"] is False and rec["top_visible"] is True
    assert rec["status"] == "questionable"
    metrics = {"frames": 1, "frames_fitted": 1, "base_not_visible_frames": 1}
    html = _report(metrics, [], [], "a folder").html()
    assert "do not show the tower&#x27;s base" in html and "--levels" in html
