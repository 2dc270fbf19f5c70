import numpy as np
import pytest

from robopercept.core.errors import DatasetFormatError
from robopercept.io.motchallenge import read_mot, read_seqinfo, write_mot
from robopercept.types import Tracks


def test_round_trip_and_formats(tmp_path):
    t = Tracks([[10, 20, 40, 80], [0, 0, 5, 5]], score=[0.9, 0.4], track_id=[3, 4])
    p = write_mot(tmp_path / "r.txt", [1], [t])
    m = read_mot(p)
    np.testing.assert_allclose(m.xyxy, t.xyxy, atol=1e-3)
    assert m.id.tolist() == [3, 4] and m.frame.tolist() == [1, 1]
    det = tmp_path / "det.txt"
    det.write_text("1,-1,10,20,30,60,0.8\n2,-1,11,21,30,60,0.7\n")  # 7 columns
    d = read_mot(det)
    assert d.cls.tolist() == [1, 1] and d.detections(2).score.tolist() == [0.7]


def test_errors_name_line(tmp_path):
    bad = tmp_path / "gt.txt"
    bad.write_text("1,1,0,0,10,10,1,1,1\n2,1,0,0,-5,10,1,1,1\n")
    with pytest.raises(DatasetFormatError, match=r"gt\.txt:2: negative box"):
        read_mot(bad)
    bad.write_text("0,1,0,0,10,10\n")
    with pytest.raises(DatasetFormatError, match=r"gt\.txt:1: frame numbers are 1-based"):
        read_mot(bad)
    bad.write_text("1,1,0,0\n")
    with pytest.raises(DatasetFormatError, match=r"gt\.txt:1: expected at least 6"):
        read_mot(bad)


def test_seqinfo(tmp_path):
    assert read_seqinfo(tmp_path / "seqinfo.ini") is None
    (tmp_path / "seqinfo.ini").write_text(
        "[Sequence]\nname=X\nseqLength=10\nimWidth=640\nimHeight=480\n"
    )
    s = read_seqinfo(tmp_path / "seqinfo.ini")
    assert s.frame_rate == 25.0 and s.length == 10 and s.img_dir == "img1"
