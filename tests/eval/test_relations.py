"""The relation metric reproduces the benchmark's self-test figures on the real logs."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.eval.relations import relation_errors
from robopercept.io.carmen import match_scans, read_carmen
from robopercept.io.relations import Relations, read_relations


@pytest.fixture(scope="module")
def laser():
    return need_dataset("laser_logs")


def test_fr079_corrected_poses_and_raw_odometry(laser) -> None:
    raw = read_carmen(laser / "freiburg-079-raw.log.gz")
    cor = read_carmen(laser / "freiburg-079-corrected.log.gz")
    rel = read_relations(laser / "freiburg-079.relations")
    idx = match_scans(cor, raw)  # the corrected log has another time base: pair by ranges
    s = relation_errors(raw.stamps[idx], cor.laser_poses, rel).summary()
    assert s["relations_scored"] == 1672
    assert s["trans_mean_m"] == pytest.approx(0.058, abs=5e-4)
    assert s["trans_std_m"] == pytest.approx(0.042, abs=5e-4)
    assert s["rot_mean_deg"] == pytest.approx(0.70, abs=5e-3)
    assert s["rot_std_deg"] == pytest.approx(0.67, abs=5e-3)
    o = relation_errors(raw.stamps, raw.odom_poses, rel).summary()
    assert o["relations_scored"] == 1685 and o["relations_missing"] == 0
    assert (round(o["trans_mean_m"], 3), round(o["trans_std_m"], 3)) == (6.504, 13.664)
    assert (round(o["rot_mean_deg"], 2), round(o["rot_std_deg"], 2)) == (30.29, 45.52)
    assert (round(o["trans_sq_mean_m2"], 2), round(o["rot_sq_mean_deg2"], 1)) == (229.01, 2989.7)


def test_intel_raw_odometry_row(laser) -> None:
    raw = read_carmen(laser / "intel-raw.log.gz")
    rel = read_relations(laser / "intel.relations")
    o = relation_errors(raw.stamps, raw.odom_poses, rel).summary()
    assert (round(o["trans_mean_m"], 3), round(o["trans_std_m"], 3)) == (7.370, 14.349)
    assert (round(o["rot_mean_deg"], 2), round(o["rot_std_deg"], 2)) == (39.17, 53.79)


def test_exact_poses_score_zero_and_missing_stamps_are_named() -> None:
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 100, 50))
    x = np.column_stack([rng.normal(0, 5, 50), rng.normal(0, 5, 50), rng.uniform(-3, 3, 50)])
    i, j = rng.integers(0, 50, 30), rng.integers(0, 50, 30)
    d = x[j, :2] - x[i, :2]
    c, s = np.cos(x[i, 2]), np.sin(x[i, 2])
    rel = np.column_stack(
        [c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], x[j, 2] - x[i, 2]]
    )
    r = Relations(None, np.r_[t[i], 555.0], np.r_[t[j], t[0]], np.vstack([rel, [0, 0, 0]]))
    # any rigid motion of the whole estimate leaves the metric unchanged
    th = 0.7
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    moved = np.column_stack([x[:, :2] @ rot.T + [3, -2], x[:, 2] + th])
    e = relation_errors(t[::-1], moved[::-1], r)
    assert e.trans.max() < 1e-9 and e.rot.max() < 1e-9
    assert e.summary()["relations_scored"] == 30 and e.missing == [555.0]
