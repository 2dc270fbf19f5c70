"""``robopercept jenga --track``: the rendered approach with truth, and a user's folder of frames."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from robopercept.cli.main import main
from robopercept.core.errors import InvalidInputError
from robopercept.io.cao import read_cao
from robopercept.io.tum import read_tum
from robopercept.pipelines.jenga_track import run_jenga_track
from robopercept.sim.datasets.jenga_approach import approach_sequence

pytestmark = pytest.mark.xdist_group("jenga-track")


def test_rendered_approach_tracked_against_truth(tmp_path: Path) -> None:
    # the model comes from the first frame's tower fit (nominal slot poses), not the truth
    run = run_jenga_track(out=tmp_path / "t", seed=3, n_frames=16)
    m = run.metrics
    assert m["frames"] == 16 and m["lost_frames"] == 0
    # measured 0.71 mm / 1.25 deg: the nominal model has no placement jitter, and the target
    # block itself sits up to 1.5 deg / 0.8 mm off its slot (truth-model runs: 0.5 mm / 0.5 deg)
    assert m["truth_median_mm"] <= 2.0 and m["truth_median_deg"] <= 2.0
    out = tmp_path / "t"
    traj = read_tum(out / "trajectory.tum")
    assert len(traj) == 16
    # the camera ends at the pre-push pose: 12 cm + half a block in front of the target
    last = run.result.results[-1].camera_T_object
    assert np.linalg.norm(last.translation) == pytest.approx(0.12 + 0.0375, abs=0.003)
    rows = (out / "tracking.csv").read_text().splitlines()
    assert len(rows) == 17 and rows[0].startswith("frame,stamp,status,quality")
    assert len(read_cao(out / "tower.cao").point_faces) >= 6 * 12  # 7 levels of blocks
    assert len(list((out / "frames").glob("*.png"))) == 16
    meta = json.loads((out / "metrics.json").read_text())
    assert meta["lost_frames"] == 0 and meta["meta"]["target"][0] >= 1
    assert "report.html" in {p.name for p in out.iterdir()}


def test_a_users_folder_of_frames_through_the_cli(tmp_path: Path) -> None:
    """A folder of frames (a stray text file, a corrupt PNG) and a camera.yaml, as a user has."""
    seq = approach_sequence(5, frames=8)
    frames = tmp_path / "frames"
    frames.mkdir()
    for k in range(len(seq)):
        cv2.imwrite(str(frames / f"f{k:03d}.png"), seq.image(k))
    (frames / "notes.txt").write_text("not a frame")
    (frames / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")  # a truncated copy
    # the video starts before the tower is in view: a blank first frame
    cv2.imwrite(str(frames / "a000.png"), np.full((480, 640, 3), 90, np.uint8))
    seq.camera.save(tmp_path / "camera.yaml")
    before = sorted(p.name for p in frames.iterdir())
    out = tmp_path / "out"
    # no --camera: a clear error (exit 2), not a guess
    assert main(["jenga", "--track", str(frames), "--out", str(out), "--quiet"]) == 2
    code = main(
        [
            "jenga", "--track", str(frames), "--camera", str(tmp_path / "camera.yaml"),
            "--levels", str(max(b.level for b in seq.blocks) + 1), "--out", str(out),
            "--quiet",
        ]
    )  # fmt: skip
    assert code == 0
    assert sorted(p.name for p in frames.iterdir()) == before  # inputs untouched
    assert len(read_tum(out / "trajectory.tum")) >= 7
    assert (out / "tracking.csv").read_text().count("\n") == 9
    bad = json.loads((out / "metrics.json").read_text())["meta"]["bad_frames"]
    # skipped and named, the rest tracked
    assert sorted(b["name"] for b in bad) == ["a000.png", "broken.png"]
    assert "tower fit failed" in next(b["reason"] for b in bad if b["name"] == "a000.png")


def test_bad_inputs(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="LEVEL,SLOT"):
        run_jenga_track(out=tmp_path / "a", target=(0, 1), n_frames=4)
    with pytest.raises(InvalidInputError, match="n_frames"):
        run_jenga_track(out=tmp_path / "b", n_frames=1)
    frames = tmp_path / "frames"
    frames.mkdir()
    with pytest.raises(InvalidInputError, match="camera"):
        run_jenga_track(frames, out=tmp_path / "c")
    with pytest.raises(InvalidInputError, match="inside the input folder"):  # never into the input
        run_jenga_track(frames, out=frames / "out", camera=approach_sequence(0, 2).camera)
    with pytest.raises(InvalidInputError, match="no block found there"):
        run_jenga_track(out=tmp_path / "d", target=(40, 1), n_frames=2)
