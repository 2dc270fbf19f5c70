import json

import pytest

from robopercept.pipelines.calibration import run_calibration


@pytest.mark.xdist_group("demo")  # shares its demo run with tests/test_docs.py
def test_demo_writes_combined_report(demo_run):
    run = demo_run
    root = run.report_path.parent
    html = run.report_path.read_text()
    assert "Camera calibration" in html and "data:image/png;base64," in html
    m = json.loads((root / "metrics.json").read_text())
    assert m["calibration_rms_px"] < 0.35
    assert m["calibration_fx_err_pct"] < 0.3 and m["calibration_cx_err_px"] < 2
    assert m["meta"]["pipelines"] == [
        "calibration",
        "sim",
        "drone",
        "track",
        "range",
        "slam",
        "force",
        "map",
        "localize",
        "visual",
        "shop",
        "recognize",
        "jenga",
        "jenga-track",
    ]
    assert m["map_ate_rmse_m"] < 0.05 and m["map_map_occupied_f1"] >= 0.95
    assert m["localize_position_rmse_m"] < 0.06 and "Laser localization" in html
    # the visual fly-through at 320x240 (seed 0: ATE 0.17 m, 0.82 of dead reckoning's)
    assert m["visual_association_purity"] >= 0.98 and m["visual_ate_m"] <= 0.35
    assert m["visual_nees_mean"] <= 6 and "Visual localization: ekf-slam" in html
    assert m["shop_items_collected"] >= 10 and m["shop_base_collisions"] == 0
    assert "Grocery shopper" in html
    # a small demo set (12 training, 10 test views per level): the full test asserts >= 0.95
    assert m["recognize_logreg_light20_f1_mean"] >= 0.9 and "Product recognition" in html
    assert m["recognize_located_depth_median_m"] < 0.06
    # one rendered tower through the bundled segmenter (measured: 0.94 deg, 1.6 mm)
    assert m["jenga_truth_levels_correct"] == 1 and m["jenga_truth_rot_deg_median"] <= 2.0
    assert "Jenga tower" in html
    # the approach of seed 0 tracked from the first frame's fit (measured: 0.57 mm / 0.33 deg)
    assert m["jenga-track_lost_frames"] == 0 and m["jenga-track_truth_median_mm"] <= 2.0
    assert m["jenga-track_truth_median_deg"] <= 2.0 and "Tracking the target block" in html
    assert m["force_balanced_accuracy_logistic"] >= 0.95 and m["force_stream_dropped"] == 0
    assert m["force_free_aborted_fraction"] <= 0.05 and "Force sensing" in html
    assert m["range_pca_gp_rmse_m"] < 1.5 and m["range_map_probability_correlation"] > 0.5
    assert m["drone_window_recall"] >= 0.95 and m["drone_area_err_median_pct"] <= 2.0
    assert m["track_mota"] >= 0.9 and m["track_idf1"] >= 0.9 and "Multi-object tracking" in html
    assert m["sim_path_length_m"] > 5 and m["sim_landmark_measurements_per_step"] > 1
    assert "Simulated dataset: office" in html
    assert m["slam_ate_rmse_m"] < 0.1 and m["slam_landmark_rmse_m"] < 0.1
    assert "SLAM: fastslam2" in html
    assert (root / "calibration" / "camera.yaml").exists()
    assert set(run.result) == set(m["meta"]["pipelines"])
    _assert_strict_json(root)


def _reject(token: str) -> None:
    raise ValueError(f"non-finite number {token} in JSON")


def _assert_strict_json(root) -> None:
    """Every JSON / JSON-lines file a run wrote parses as strict JSON (NaN/Infinity rejected)."""
    files = [*root.rglob("*.json"), *root.rglob("*.jsonl")]
    assert any(f.suffix == ".jsonl" for f in files) and len(files) >= 7, files
    for f in files:
        text = f.read_text()
        docs = text.splitlines() if f.suffix == ".jsonl" else [text]
        for k, doc in enumerate(docs, 1):
            try:
                json.loads(doc, parse_constant=_reject)
            except ValueError as exc:
                raise AssertionError(f"{f}:{k}: {exc}") from None


def test_default_calibration_is_reproducible(tmp_path):
    a = run_calibration(out=tmp_path / "a", seed=4, n_views=8)
    b = run_calibration(out=tmp_path / "b", seed=4, n_views=8)
    assert (tmp_path / "a" / "metrics.json").read_bytes() == (
        tmp_path / "b" / "metrics.json"
    ).read_bytes()
    assert (tmp_path / "a" / "camera.yaml").read_bytes() == (
        tmp_path / "b" / "camera.yaml"
    ).read_bytes()
    assert a.metrics["views_used"] == 8 == b.metrics["views_used"]
