"""``robopercept localize`` as a user runs it: their raw log on the map ``robopercept map`` made
from the corrected log, scored against the corrected poses."""

from __future__ import annotations

import json

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.cli.main import main
from robopercept.errors import InvalidInputError
from robopercept.io.carmen import match_scans, read_carmen, write_carmen
from robopercept.pipelines.localization import run_localization


def test_localize_cli_on_a_raw_log_and_the_map_of_its_corrected_log(tmp_path) -> None:
    d = need_dataset("laser_logs")
    raw = read_carmen(d / "intel-raw.log.gz")
    cor = read_carmen(d / "intel-corrected.log.gz")
    # the corrected log holds 910 of the 13,631 raw scans (with their corrected poses)
    idx = match_scans(cor, raw)
    s0 = int(idx[0])
    cor_log = d / "intel-corrected.log.gz"
    raw_log = write_carmen(tmp_path / "intel-raw.log", raw.subset(slice(s0 - 20, s0 + 1480)))
    m_out, l_out = tmp_path / "map", tmp_path / "loc"
    assert (
        main(["map", str(cor_log), "--method", "given-poses", "--out", str(m_out), "--quiet"]) == 0
    )
    args = ["localize", str(raw_log), "--map", str(m_out / "map.yaml")]
    # no --initial: the run starts at the first scan the reference holds, from its pose
    assert main([*args, "--reference", str(cor_log), "--out", str(l_out), "--quiet"]) == 0
    m = json.loads((l_out / "metrics.json").read_text())
    # measured 0.04 m RMS (seed 0) on these 1500 scans (~5 min of log)
    assert m["scans"] == 1480 and m["scans_scored"] >= 80
    assert m["converged"] == 1 and m["position_rmse_m"] <= 0.10 and m["heading_rmse_deg"] < 3
    assert m["nees_median"] is not None and m["particles_mean"] >= 1000
    tum = np.loadtxt(l_out / "trajectory.tum")
    assert tum.shape == (1480, 8)
    assert (l_out / "report.html").is_file() and (l_out / "error.png").is_file()
    # a log without its map, a malformed start pose: clear errors (exit 2), nothing written
    assert main(["localize", str(raw_log), "--out", str(tmp_path / "o2"), "--quiet"]) == 2
    assert main([*args, "--initial", "1,2", "--out", str(tmp_path / "o3"), "--quiet"]) == 2
    ini = ",".join(f"{v:.6f}" for v in cor.laser_poses[0])  # an explicit start: all 1500 scans
    o4 = tmp_path / "o4"
    assert main([*args, "--initial", ini, "--out", str(o4), "--quiet"]) == 0
    assert json.loads((o4 / "metrics.json").read_text())["scans"] == 1500
    assert not (tmp_path / "o2").exists() and not (tmp_path / "o3").exists()


def test_localize_cli_through_freiburg_079s_odometry_fault(tmp_path) -> None:
    d = need_dataset("laser_logs")
    raw = read_carmen(d / "freiburg-079-raw.log.gz")
    cor_log = d / "freiburg-079-corrected.log.gz"
    s0 = int(match_scans(read_carmen(cor_log), raw)[0])
    raw_log = write_carmen(tmp_path / "fr079-raw.log", raw.subset(slice(s0, s0 + 1000)))
    # walls marked to 50 m: with the 20 m default the long corridor's far walls are missing
    map_args = ["map", str(cor_log), "--method", "given-poses", "--beam-range", "50"]
    assert main([*map_args, "--out", str(tmp_path / "map"), "--quiet"]) == 0
    # at scans 852-862 the raw odometry reports ~0.1 m per scan forward while the robot moves
    # ~0.1 m per scan backward: only the scan-matched proposal carries the filter through
    args = ["localize", str(raw_log), "--map", str(tmp_path / "map" / "map.yaml")]
    args += ["--reference", str(cor_log), "--proposal", "scan-matched", "--max-beam-range", "50"]
    assert main([*args, "--out", str(tmp_path / "loc"), "--quiet"]) == 0
    m = json.loads((tmp_path / "loc" / "metrics.json").read_text())
    # measured 0.074 m RMS, worst 0.51 m (one scan, recovered the next); the whole log (4,934
    # scans) 0.163 m, worst 1.32 m; with the odometry proposal lost at scan 856
    assert m["converged"] == 1 and m["position_rmse_m"] <= 0.10, m
    assert m["position_max_m"] < 0.8


@pytest.mark.parametrize("seed", [1, 2])
def test_a_simulated_run_tracked_and_localized_globally(tmp_path, seed) -> None:
    from robopercept.sim.run import SimConfig, simulate

    sim = simulate(
        "office",
        tmp_path / "sim",
        steps=400,
        seed=seed,
        config=SimConfig(image_every=0, pinhole=False),
    )
    run = run_localization(sim.out, out=tmp_path / "t", seed=seed)
    # measured 0.025 m RMS at seed 0 (900 steps); the office walls are exact, odometry is not
    assert run.metrics["position_rmse_m"] < 0.06 and run.metrics["converged"] == 1
    glob = run_localization(sim.out, out=tmp_path / "g", seed=seed, global_localization=True)
    assert glob.metrics["converged"] == 1 and glob.metrics["position_rmse_m"] < 0.06
    with pytest.raises(InvalidInputError):
        run_localization(sim.out, out=tmp_path / "b", model="sonar")
