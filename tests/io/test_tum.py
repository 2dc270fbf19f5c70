import numpy as np
import pytest

from robopercept.core.errors import DatasetFormatError
from robopercept.io.tum import read_tum, write_tum
from robopercept.types import Trajectory


def test_round_trip(tmp_path):
    tr = Trajectory([0.0, 0.1, 0.2], [[0, 0, 0.1], [1, 0.5, 2.0], [2, 1, -3.0]])
    write_tum(tmp_path / "t.tum", tr)
    back = read_tum(tmp_path / "t.tum", planar=True)
    np.testing.assert_allclose(back.poses, tr.poses, atol=1e-8)
    assert read_tum(tmp_path / "t.tum").poses.shape == (3, 7)


def test_errors_name_line(tmp_path):
    p = tmp_path / "bad.tum"
    p.write_text("# header\n0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 1\n")
    with pytest.raises(DatasetFormatError, match=r"bad\.tum:3: expected 8 numbers"):
        read_tum(p)
    p.write_text("0 0 0 0 0 0 0 x\n")
    with pytest.raises(DatasetFormatError, match=r"bad\.tum:1: not a number"):
        read_tum(p)
