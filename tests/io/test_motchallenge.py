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


def test_huge_ids_are_refused(tmp_path):
    """Reliability D10: ids beyond 2^53 would collapse into one id once read as floats."""
    p = tmp_path / "gt.txt"
    p.write_text("1,100000000000000000001,1,1,5,5,1,1,1\n1,100000000000000000002,9,9,5,5,1,1,1\n")
    with pytest.raises(DatasetFormatError, match=r"gt.txt:1: ids are integers below 2\^53"):
        read_mot(p)


def test_an_empty_ground_truth_scores_nothing(tmp_path):
    """Reliability D31: an empty gt.txt gave MOTA -37; now the accuracy metrics are undefined."""
    from robopercept.eval.mot import evaluate_mot

    (tmp_path / "gt.txt").write_text("")
    (tmp_path / "t.txt").write_text("1,1,1,1,5,5,1,-1,-1,-1\n2,1,2,1,5,5,1,-1,-1,-1\n")
    m = evaluate_mot(read_mot(tmp_path / "gt.txt"), read_mot(tmp_path / "t.txt"), 2)
    assert np.isnan(m["mota"]) and np.isnan(m["idf1"]) and m["num_gt_dets"] == 0
