"""``robopercept map`` as a user runs it: a CARMEN log with its relations beside it."""

from __future__ import annotations

import json
import shutil

import numpy as np
from tests.conftest import need_dataset

from robopercept.cli.main import main
from robopercept.io.carmen import read_carmen, write_carmen
from robopercept.io.posegraph import read_pose_graph
from robopercept.mapping.occupancy import load_map_server


def test_map_cli_on_a_log_with_relations(tmp_path) -> None:
    d = need_dataset("laser_logs")
    raw = read_carmen(d / "intel-raw.log.gz").subset(slice(0, 600))
    log = write_carmen(tmp_path / "intel-raw.log", raw)
    with open(log, "a") as fh:
        fh.write("FLASER 180 1.0 1.0\n")  # a truncated last line, as a log cut short has
    shutil.copy(d / "intel.relations", tmp_path / "intel.relations")
    out = tmp_path / "out"
    assert main(["map", str(log), "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["scans"] == 600 and m["scans_skipped"] == 1
    assert any("FLASER line has" in p for p in m["meta"]["log_problems"])
    # relations outside these 600 scans are counted as missing, the rest scored
    assert m["relation_relations_scored"] >= 40 and m["relation_relations_missing"] > 1000
    assert m["relation_trans_mean_m"] < 0.05
    g = load_map_server(out / "map.yaml")
    assert g.resolution == 0.05 and (g.probability() > 0.65).sum() > 500
    assert len(read_pose_graph(out / "graph.g2o")) == m["nodes"]
    tum = np.loadtxt(out / "trajectory.tum")
    assert tum.shape == (600, 8)
    # given poses (here: raw odometry) work without SLAM; a missing log is a clear error
    assert (
        main(["map", str(log), "--method", "given-poses", "--out", str(tmp_path / "o2"), "--quiet"])
        == 0
    )
    assert main(["map", str(tmp_path / "nope.log"), "--out", str(tmp_path / "o3")]) == 2
