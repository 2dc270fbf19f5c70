"""Occupancy grids: the inverse sensor model, map_server files, maps of the corrected logs."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.errors import DatasetFormatError
from robopercept.geometry import SE2
from robopercept.mapping.occupancy import (
    integrate_scans,
    load_map_server,
    occupancy_grid,
    save_map_server,
    ternary,
)
from robopercept.types import GridMap


def test_beams_clear_and_mark() -> None:
    g = GridMap.zeros(10, 10, 0.1, origin=SE2(-5, -5, 0))
    # three beams from the origin along +x: a hit at 3 m, no return (max range 8), a hit at 2 m
    integrate_scans(
        g,
        np.zeros((1, 3)),
        np.array([[3.0, 8.0, 2.0]]),
        np.array([0.0, np.pi / 2, np.pi]),
        max_range=8.0,
        clear_range=4.0,
    )
    t = ternary(g, occupied=0.6, free=0.45)  # one beam: log-odds -0.4 -> p 0.40
    rc, _ = g.world_to_cell(
        np.array([[3.0, 0.0], [1.5, 0.0], [0.0, 3.9], [0.0, 4.5], [-2.0, 0.0], [-1.0, 0.0]])
    )
    v = t[rc[:, 0], rc[:, 1]]
    assert v.tolist() == [
        100,
        0,
        0,
        -1,
        100,
        0,
    ]  # a no-return beam clears up to clear_range, marks nothing
    assert (t == 100).sum() == 2


def test_map_server_round_trip(tmp_path) -> None:
    g = GridMap.zeros(4, 3, 0.05, origin=SE2(-1.0, 2.0, 0.0))
    g.log_odds[10:12, :] = 3.0
    g.log_odds[20:30, 5:50] = -3.0
    _, yml = save_map_server(g, tmp_path / "map.yaml")
    back = load_map_server(yml)
    assert back.shape == g.shape and back.resolution == 0.05
    assert (back.origin.x, back.origin.y) == (-1.0, 2.0)
    np.testing.assert_array_equal(ternary(back), ternary(g))
    (tmp_path / "bad.yaml").write_text("image: none.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(DatasetFormatError, match="missing or unreadable"):
        load_map_server(tmp_path / "bad.yaml")


def test_corrected_logs_give_sharp_maps() -> None:
    from robopercept.io.carmen import read_carmen

    log = read_carmen(need_dataset("laser_logs") / "intel-corrected.log.gz")
    g = occupancy_grid(log.laser_poses, log.ranges, log.angles, max_range=log.max_range)
    t = ternary(g)
    # the Intel lab: ~ 30 x 30 m of corridors and rooms
    assert 500 < g.shape[0] < 1200 and 500 < g.shape[1] < 1200
    occ, free = (t == 100).sum(), (t == 0).sum()
    assert free > 150_000 and 5_000 < occ < 60_000
