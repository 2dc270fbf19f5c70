"""The SLAM pipeline and CLI: outputs on the default simulated run, dataset recognition."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.cli.main import main
from robopercept.errors import InvalidInputError
from robopercept.io.tum import read_tum
from robopercept.pipelines.slam import load_slam_dataset, run_slam_pipeline


def test_default_run_writes_every_output(tmp_path: Path) -> None:
    run = run_slam_pipeline(out=tmp_path, method="fastslam2", particles=50, steps=600)
    for f in ("trajectory.tum", "landmarks.csv", "metrics.json", "report.html"):
        assert (tmp_path / f).stat().st_size > 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["ate_rmse_m"] < 0.1 and m["landmark_rmse_m"] < 0.1
    assert m["dead_reckoning_ate_rmse_m"] > 3 * m["ate_rmse_m"]
    assert m["meta"]["method"] == "fastslam2" and m["meta"]["trajectory"] == "path"
    traj = read_tum(tmp_path / "trajectory.tum", planar=True)
    assert np.allclose(traj.poses, run.result.trajectory.poses, atol=1e-8)
    assert "data:image/png;base64" in (tmp_path / "report.html").read_text()


def test_localization_metrics_are_unaligned(tmp_path: Path) -> None:
    run = run_slam_pipeline(out=tmp_path, method="ekf-loc", steps=400)
    m = run.metrics
    assert m["ate_rmse_m"] == m["ate_rmse_unaligned_m"] and m["ate_rmse_m"] < 0.05
    assert m["nees_lo95"] < 3.0 < m["nees_hi95"]


def test_dataset_recognition(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="not an MRCLAM folder"):
        load_slam_dataset(tmp_path)
    log = load_slam_dataset(need_dataset("mrclam") / "MRCLAM_Dataset6_raw", robot=3)
    assert log.name.endswith("Robot3") and log.meta["form"] == "raw"


def test_cli_slam_on_mrclam_and_bad_robot(tmp_path: Path) -> None:
    d = need_dataset("mrclam") / "MRCLAM_Dataset1"
    out = tmp_path / "ekf"
    assert (
        main(["slam", str(d), "--method", "ekf-loc", "--robot", "4", "--out", str(out), "--quiet"])
        == 0
    )
    m = json.loads((out / "metrics.json").read_text())
    assert m["ate_rmse_m"] < 0.2 and m["meta"]["landmark_swap_fixed"] is True
    assert main(["slam", str(d), "--robot", "9", "--out", str(tmp_path / "x"), "--quiet"]) == 2


def test_loader_counters_reach_metrics(tmp_path: Path) -> None:
    """Reliability D15: the MRCLAM loader's drop counters are written to metrics.json."""
    d = need_dataset("mrclam") / "MRCLAM_Dataset1"
    run = run_slam_pipeline(d, out=tmp_path / "o", method="dead-reckoning", robot=2)
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    loader = {k: v for k, v in m.items() if k.startswith("loader_")}
    assert loader and set(loader) == {f"loader_{k}" for k in run.truth.counters}
    assert "loader_measurements_out_of_order" in loader


def test_slam_cli_calibrate_noise_writes_noise_json(tmp_path, capsys):
    """``robopercept slam --calibrate-noise`` on a simulated run (truth available): the models
    written to noise.json are the ones the run used, and the run's NEES is the calibrated one."""
    out = tmp_path / "s"
    argv = ["slam", "--method", "ekf-loc", "--steps", "400", "--calibrate-noise"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    noise = json.loads((out / "noise.json").read_text())
    m = json.loads((out / "metrics.json").read_text())
    assert noise["reference"] == "truth" and noise["method"] == "ekf-loc"
    assert {"alpha", "time_var"} <= set(noise["motion"]) and noise["sensor"]["sigma_range"] > 0
    assert m["nees_mean"] == pytest.approx(noise["nees_after"][0], abs=1e-3)
    # the simulator's own noise models are the truth: calibration keeps them consistent
    assert 1.0 <= m["nees_mean"] <= 6.0
    assert (
        main(
            [
                "slam",
                "--method",
                "least-squares",
                "--calibrate-noise",
                "--steps",
                "50",
                "--out",
                str(tmp_path / "x"),
            ]
        )
        == 2
    )
    assert "calibrate" in capsys.readouterr().err
