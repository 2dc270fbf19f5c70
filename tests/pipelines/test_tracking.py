import json

import cv2
import numpy as np

from robopercept.cli.main import main
from robopercept.detect import ColorBlobDetector
from robopercept.io.motchallenge import read_mot
from robopercept.sim.crossing import make_crossing_sequence


def _mot_folder(root, frames=30):
    seq = make_crossing_sequence(n_objects=4, n_frames=frames, seed=2)
    (root / "img1").mkdir(parents=True)
    (root / "gt").mkdir()
    (root / "det").mkdir()
    det = ColorBlobDetector()
    lines = []
    for f, img in seq.frames():
        cv2.imwrite(str(root / "img1" / f"{f:06d}.png"), img)
        d = det.detect(img)
        lines += [
            f"{f},-1,{b[0]},{b[1]},{b[2] - b[0]},{b[3] - b[1]},{s:.3f},-1,-1,-1"
            for b, s in zip(d.xyxy, d.score, strict=True)
        ]
    (root / "det" / "det.txt").write_text("\n".join(lines) + "\n")
    gt = seq.ground_truth()
    (root / "gt" / "gt.txt").write_text(
        "\n".join(
            f"{gt.frame[k]},{gt.id[k]},{x1},{y1},{x2 - x1},{y2 - y1},1,1,{gt.visibility[k]:.3f}"
            for k, (x1, y1, x2, y2) in enumerate(gt.xyxy)
        )
        + "\n"
    )
    return seq


def test_track_mot_folder_with_public_detections(tmp_path, capsys):
    _mot_folder(tmp_path / "SEQ")
    out = tmp_path / "out"
    assert (
        main(["track", str(tmp_path / "SEQ"), "--detector", "det", "--out", str(out), "--quiet"])
        == 0
    )
    m = json.loads((out / "metrics.json").read_text())
    assert m["mota"] > 0.8 and m["idf1"] > 0.8 and m["meta"]["frame_rate"] == 25.0  # no seqinfo.ini
    tracks = read_mot(out / "tracks.txt")
    assert len(tracks) > 50
    header = (out / "landmarks.csv").read_text().splitlines()[0]
    assert header.startswith("frame,stamp,track_id") and "bearing" in header
    assert (out / "report.html").exists() and any((out / "frames").iterdir())
    assert (
        main(
            [
                "track",
                str(tmp_path / "SEQ"),
                "--detector",
                "gt-noise",
                "--out",
                str(tmp_path / "o2"),
                "--quiet",
            ]
        )
        == 0
    )
    capsys.readouterr()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["track", str(empty), "--out", str(tmp_path / "o3")]) == 2
    assert "no images found" in capsys.readouterr().err


def test_track_video_and_default(tmp_path):
    seq = make_crossing_sequence(n_objects=3, n_frames=60, seed=5)
    video = tmp_path / "clip.avi"
    vw = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, seq.size)
    for _, img in seq.frames():
        vw.write(img)
    vw.release()
    assert main(["track", str(video), "--out", str(tmp_path / "v"), "--quiet"]) == 0
    m = json.loads((tmp_path / "v" / "metrics.json").read_text())
    assert m["frames"] == 60 and m["tracks"] >= 3 and "mota" not in m  # no ground truth for a video
    assert main(["track", "--out", str(tmp_path / "d"), "--quiet"]) == 0
    d = json.loads((tmp_path / "d" / "metrics.json").read_text())
    assert d["mota"] >= 0.9 and d["idf1"] >= 0.9
    lm = np.genfromtxt(tmp_path / "d" / "landmarks.csv", delimiter=",", names=True)
    assert np.all(
        np.abs(lm["bearing"]) < 1.0
    )  # simulated camera: bearings within the field of view


def test_detections_outside_the_image_are_dropped_and_counted(tmp_path):
    """Reliability D31: det.txt rows wholly outside the image no longer become tracks."""
    seq_dir = tmp_path / "SEQ"
    _mot_folder(seq_dir, frames=20)
    assert (
        main(["track", str(seq_dir), "--detector", "det", "--out", str(tmp_path / "a"), "--quiet"])
        == 0
    )
    det = seq_dir / "det" / "det.txt"
    extra = [f"{f},-1,{5000 + f},{4000},40,40,0.99,-1,-1,-1" for f in range(1, 21)]
    det.write_text(det.read_text() + "\n".join(extra) + "\n")
    assert (
        main(["track", str(seq_dir), "--detector", "det", "--out", str(tmp_path / "b"), "--quiet"])
        == 0
    )
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert b["detections_outside_image"] == 20 and a["detections_outside_image"] == 0
    assert b["mota"] == a["mota"] and b["idf1"] == a["idf1"]
