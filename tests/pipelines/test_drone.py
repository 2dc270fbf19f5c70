import json

from robopercept.cli.main import main
from robopercept.pipelines.drone import run_drone


def test_simulated_flyby_windows_and_areas(tmp_path):
    run = run_drone(tmp_path / "d", n_frames=40, seed=0)
    m = run.metrics
    assert m["window_recall"] >= 0.95 and m["window_precision"] >= 0.95, m
    assert m["area_err_median_pct"] <= 2.0
    assert m["area_err_reference_median_pct"] <= 5.0  # 2 reference images
    # the seed's linear-in-distance scaling and the fronto-parallel formula are far worse
    assert m["area_err_reference_linear_median_pct"] > 3 * m["area_err_reference_median_pct"]
    assert m["area_err_fronto_median_pct"] > 3 * m["area_err_median_pct"]
    lines = (tmp_path / "d" / "detections.jsonl").read_text().splitlines()
    assert len(lines) == 40
    first = json.loads(lines[0])
    assert {"frame", "windows", "persons", "proceed"} <= set(first)
    w = first["windows"][0]
    assert {"centre", "polygon", "area_m2", "distance_m"} <= set(w) and 2 <= w["distance_m"] <= 10
    html = run.report_path.read_text()
    assert (
        "area error vs distance" in html.lower() and "reference-image calibration" in html.lower()
    )


def test_cli_drone_errors(tmp_path, capsys):
    assert main(["drone", "--frames", "3", "--person", "yolo", "--out", str(tmp_path / "x")]) == 2
    assert "person detector" in capsys.readouterr().err
    assert main(["track", "--detector", "sift", "--out", str(tmp_path / "y")]) == 2
    assert "onnx:MODEL" in capsys.readouterr().err


def test_drone_on_a_video_with_a_bad_frame(tmp_path):
    import cv2
    import numpy as np

    from robopercept.pipelines.drone import simulated_flyby

    _, frames = simulated_flyby(4)
    imgs = [f.image for f in frames]
    folder = tmp_path / "imgs"
    folder.mkdir()
    for k, im in enumerate(imgs):
        cv2.imwrite(str(folder / f"f{k:02d}.png"), im)
    (folder / "f99.png").write_bytes(b"broken")  # unreadable: counted, not fatal
    cv2.imwrite(str(folder / "f50.png"), np.zeros((10, 10, 3), np.uint8))  # wrong size: skipped
    run = run_drone(tmp_path / "o", source=folder, distance=6.0, person="none")
    assert run.metrics["bad_frames"] == 2 and run.metrics["windows_detected"] >= 4
    assert "window_recall" not in run.metrics  # no ground truth for real footage
