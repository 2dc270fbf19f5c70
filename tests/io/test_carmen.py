"""CARMEN logs, relation files and pose graphs: real files, their traps, and bad lines."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.errors import DatasetFormatError
from robopercept.io.carmen import beam_angles, match_scans, read_carmen, write_carmen
from robopercept.io.posegraph import read_pose_graph, write_g2o
from robopercept.io.relations import read_relations


@pytest.fixture(scope="module")
def laser() -> Path:
    return need_dataset("laser_logs")


def test_raw_and_corrected_logs(laser) -> None:
    raw = read_carmen(laser / "intel-raw.log.gz")
    assert len(raw) == 13631 and raw.ranges.shape == (13631, 180) and raw.skipped == 0
    assert raw.odom.shape == (26915, 4)
    assert raw.max_range == pytest.approx(81.83)
    assert np.sum(raw.ranges >= raw.max_range - 1e-3) == 68313  # no-return readings
    np.testing.assert_allclose(raw.angles[[0, 90, 179]], np.radians([-90, 0, 89]))
    assert np.sum(np.diff(raw.stamps) < 0) == 631  # trap 1: not monotonic in file order
    cor = read_carmen(laser / "intel-corrected.log.gz")
    idx = match_scans(cor, raw)
    assert len(cor) == 910 and np.all(idx >= 0) and np.all(np.diff(idx) > 0)
    fr = read_carmen(laser / "freiburg-079-raw.log.gz")
    assert fr.ranges.shape == (4934, 360) and fr.max_range == pytest.approx(81.91)
    np.testing.assert_allclose(np.diff(fr.angles), np.pi / 360)
    assert beam_angles(361)[-1] == pytest.approx(np.pi / 2)


def test_bad_lines_are_counted_and_named(tmp_path) -> None:
    r = " ".join(["1.00"] * 180)
    good = f"FLASER 180 {r} 0 0 0 0 0 0 10.0 h 0"
    lines = [
        good,
        f"FLASER 180 {r} 0 0",  # truncated
        "FLASER 90 " + " ".join(["1.0"] * 90) + " 0 0 0 0 0 0 11.0 h 0",  # wrong beam count
        "ODOM 0 0 0 0 0 0 12.0 h 0",
        "ODOM 0 0",  # truncated
        good.replace("10.0 h", "13.0 h"),
    ]
    p = tmp_path / "x.log.gz"
    p.write_bytes(gzip.compress(("\n".join(lines) + "\n").encode()))
    log = read_carmen(p)
    assert len(log) == 2 and log.skipped == 3 and log.odom.shape == (1, 4)
    assert any(":2: FLASER line has" in m for m in log.problems)
    assert any(":3: scan with 90 beams in a log of 180-beam scans" in m for m in log.problems)
    out = write_carmen(tmp_path / "w.log", log, poses=np.ones((2, 3)))
    back = read_carmen(out)
    np.testing.assert_allclose(back.laser_poses, 1.0)
    np.testing.assert_array_equal(back.ranges, log.ranges)
    (tmp_path / "empty.log").write_text("PARAM a b\n")
    with pytest.raises(DatasetFormatError, match="no laser scans"):
        read_carmen(tmp_path / "empty.log")
    (tmp_path / "bad.gz").write_bytes(gzip.compress(b"FLASER 1 1 0 0 0 0 0 0 1 h 0\n")[:-6])
    with pytest.raises(DatasetFormatError, match="gzip"):
        read_carmen(tmp_path / "bad.gz")


def test_relations_and_bad_lines(laser, tmp_path) -> None:
    rel = read_relations(laser / "freiburg-079.relations")
    assert len(rel) == 1685 and np.all(np.abs(rel.rel[:, :2]) < 3)
    p = tmp_path / "r.relations"
    p.write_text("1 2 0 0 0 0 0 0\n1 2 x 0 0 0 0 0\n")
    with pytest.raises(DatasetFormatError, match=r"r\.relations:2"):
        read_relations(p)


def test_pose_graphs(laser, tmp_path) -> None:
    g = read_pose_graph(laser / "pose_graphs" / "input_INTEL_g2o.g2o")
    assert len(g) == 1228 and len(g.edges) == 1483 and g.fixed.sum() == 1
    t = read_pose_graph(laser / "pose_graphs" / "M3500_P_toro.graph")
    assert len(t) == 3500 and len(t.edges) == 5453
    # TORO's information order I11 I12 I22 I33 I13 I23
    np.testing.assert_allclose(
        t.information[0],
        [[44.484755, -3.659513, 0], [-3.659513, 376.666983, 0], [0, 0, 9745.79165]],
    )
    back = read_pose_graph(write_g2o(tmp_path / "t.g2o", t))
    np.testing.assert_allclose(back.information, t.information, atol=1e-6)
    np.testing.assert_allclose(back.poses, t.poses, atol=1e-6)
    p = tmp_path / "u.g2o"
    p.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE3:QUAT 1 0 0 0 0 0 0 1\n")
    with pytest.raises(DatasetFormatError, match=r"u\.g2o:2: unknown tag 'VERTEX_SE3:QUAT'"):
        read_pose_graph(p)
    p.write_text("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n")
    chain = read_pose_graph(p)  # no vertices: initialised along the edges
    np.testing.assert_allclose(chain.poses[:, 0], [0, 1, 2])
    p.write_text("EDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n")
    with pytest.raises(DatasetFormatError, match="not positive definite"):
        read_pose_graph(p)
