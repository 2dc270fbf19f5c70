"""Laser SLAM from the raw benchmark logs, scored with the benchmark's relations; maps
against the maps of the corrected logs.

The whole logs take minutes (full-log figures are in docs/accuracy.md, from
``benchmarks/bench_laser.py``); these tests run the first part of each log and score the
relations inside it.
"""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.eval.relations import relation_errors
from robopercept.io.carmen import match_scans, read_carmen
from robopercept.io.relations import read_relations
from robopercept.pipelines.mapping import map_agreement
from robopercept.slam.laser_slam import laser_slam


def _run(name: str, n: int):
    d = need_dataset("laser_logs")
    raw = read_carmen(d / f"{name}-raw.log.gz").subset(slice(0, n))
    cor = read_carmen(d / f"{name}-corrected.log.gz")
    res = laser_slam(raw)
    err = relation_errors(res.stamps, res.poses, read_relations(d / f"{name}.relations"))
    idx = match_scans(cor, raw)
    ok = idx >= 0
    agree = map_agreement(cor.subset(np.flatnonzero(ok)), res.poses[idx[ok]], cor.laser_poses[ok])
    return res, err.summary(), agree


@pytest.mark.realdata
def test_intel_graph_slam() -> None:
    res, s, agree = _run("intel", 2000)
    # measured: 0.018 m, 0.21 deg on the 246 relations inside the first 2000 scans; the whole
    # log: 0.0163 +- 0.0124 m, 0.26 deg (Cartographer 0.0229, graph mapping 0.031)
    assert s["relations_scored"] >= 240
    assert s["trans_mean_m"] <= 0.03 and s["rot_mean_deg"] <= 0.5
    assert res.loop_closures >= 1
    # map vs the corrected log's map, 5 cm cells, one-cell tolerance: 0.794 on this part (fewer
    # scans per cell), 0.915 on the whole log (docs/accuracy.md)
    assert agree["occupied_f1"] >= 0.72


@pytest.mark.realdata
def test_fr079_graph_slam() -> None:
    res, s, agree = _run("freiburg-079", 1200)
    # measured 0.032 m, 0.56 deg on these 287 relations; the whole log 0.0435 +- 0.0356 m (with
    # one candidate per loop search one machine gave 0.67 m there: docs/accuracy.md)
    assert s["relations_scored"] >= 280
    assert s["trans_mean_m"] <= 0.06 and s["rot_mean_deg"] <= 1.0
    assert res.loop_closures >= 5
    # 0.891 on this part, 0.869 on the whole log
    assert agree["occupied_f1"] >= 0.78
