"""Probe replay, areas "MOT / track" (MOT, 24 cases) and "Drone" (DRN, 9): damaged MOTChallenge
files and frames, nonsense boxes and scores, tracker API misuse, and the drone's options and
photo folders. Runs on the first 12 frames of the real PETS09-S2L1 sequence."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from tests.probe._harness import Probe, api_error, strict_json
from tests.probe.conftest import fresh_mot, png_bomb

from robopercept.track.mot import MultiObjectTracker, TrackerConfig
from robopercept.types import Detections

TRACK = ("--detector", "det", "--frame-every", "0", "--quiet")


def _det_rows(seq: Path) -> list[str]:
    return (seq / "det" / "det.txt").read_text().splitlines()


def _write_det(seq: Path, rows: list[str], encoding: str = "utf-8") -> None:
    (seq / "det" / "det.txt").write_bytes(("\n".join(rows) + "\n").encode(encoding))


def _track(probe: Probe, seq: Path, name: str = "o", *extra: str) -> dict:
    return probe.runs("track", seq, *TRACK, *extra, "--out", probe.path(name))


@pytest.fixture
def baseline(mot_seq: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("base") / "o"
    return Probe(out.parent).runs("track", mot_seq, *TRACK, "--out", out)


MALFORMED_DET = {
    "short line": lambda r: [*r[:3], "1,-1,500,158", *r[3:]],
    "NaN": lambda r: [*r[:3], "2,-1,nan,158,30,70,50,-1,-1,-1", *r[3:]],
    "Inf": lambda r: [*r[:3], "2,-1,500,158,inf,70,50,-1,-1,-1", *r[3:]],
    "negative width": lambda r: [*r[:3], "2,-1,500,158,-30,70,50,-1,-1,-1", *r[3:]],
    "frame 0": lambda r: ["0,-1,500,158,30,70,50,-1,-1,-1", *r],
    "frame 3.5": lambda r: [*r[:3], "3.5,-1,500,158,30,70,50,-1,-1,-1", *r[3:]],
    "non-UTF-8": None,
}


@pytest.mark.parametrize("case", list(MALFORMED_DET))
def test_mot01_malformed_det_txt_is_refused_with_file_and_line(
    probe: Probe, mot_seq: Path, case: str
) -> None:
    """MOT-01: the malformed part of the 13 det.txt variants (the benign ones: MOT-01b)."""
    seq = fresh_mot(mot_seq, probe.tmp)
    rows = _det_rows(seq)
    if case == "non-UTF-8":
        data = ("\n".join(rows) + "\n").encode()
        (seq / "det" / "det.txt").write_bytes(data[:200] + b"\xff\xfe" + data[200:])
    else:
        _write_det(seq, MALFORMED_DET[case](rows))
    probe.refused("track", seq, *TRACK, "--out", probe.path("o"), names=["det.txt"])


@pytest.mark.parametrize("case", ["spaces", "latin-1", "BOM", "CRLF", "shuffled", "empty"])
def test_mot01b_format_variants_of_det_txt(
    probe: Probe, mot_seq: Path, baseline: dict, case: str
) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    rows = _det_rows(seq)
    if case == "spaces":
        _write_det(seq, [", ".join(r.split(",")) for r in rows])
    elif case == "latin-1":  # only ASCII digits: the same bytes, read the same
        _write_det(seq, rows, "latin-1")
    elif case == "BOM":
        (seq / "det" / "det.txt").write_bytes(b"\xef\xbb\xbf" + ("\n".join(rows) + "\n").encode())
    elif case == "CRLF":
        (seq / "det" / "det.txt").write_bytes(("\r\n".join(rows) + "\r\n").encode())
    elif case == "shuffled":
        _write_det(seq, list(np.random.default_rng(0).permutation(rows)))
    else:
        (seq / "det" / "det.txt").write_text("")
        m = _track(probe, seq)  # no detections: no tracks, every truth box missed
        assert m["tracks"] == 0 and m["fn"] == baseline["num_gt_dets"]
        return
    assert _track(probe, seq)["mota"] == pytest.approx(baseline["mota"])


def test_mot02_zero_area_and_1e300_boxes(probe: Probe, mot_seq: Path, baseline: dict) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    rows = _det_rows(seq)
    _write_det(
        seq, [*rows, "4,-1,100,100,0,0,50,-1,-1,-1", "5,-1,1e300,1e300,1e300,1e300,50,-1,-1,-1"]
    )
    m = _track(probe, seq)
    assert m["detections_outside_image"] == 2 and m["mota"] == pytest.approx(baseline["mota"])


def test_mot03_boxes_outside_the_image(probe: Probe, mot_seq: Path, baseline: dict) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    rows = _det_rows(seq)
    far = [f"{f},-1,{2000 + 10 * f},3000,40,90,60,-1,-1,-1" for f in range(1, 13)]
    _write_det(seq, rows + far)
    m = _track(probe, seq)
    assert m["detections_outside_image"] == 12
    assert m["mota"] >= baseline["mota"] - 0.05


def test_mot04_exact_duplicates(probe: Probe, mot_seq: Path, baseline: dict) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    rows = _det_rows(seq)
    _write_det(seq, rows + rows[:5])
    m = _track(probe, seq)
    assert m["duplicate_detections"] == 5 and m["mota"] == pytest.approx(baseline["mota"])


@pytest.mark.parametrize(("case", "score"), [("MOT-05", -5.0), ("MOT-06", 1e6)])
def test_mot05_mot06_scores_on_any_scale(
    probe: Probe, mot_seq: Path, baseline: dict, case: str, score: float
) -> None:
    """MOT-05 scores of -5 (DG), MOT-06 scores x 1e6 (D31): the quantile scale is unmoved."""
    seq = fresh_mot(mot_seq, probe.tmp)
    rows = []
    for r in _det_rows(seq):
        f = r.split(",")
        f[6] = repr(float(f[6]) * score) if score > 0 else repr(float(f[6]) + score)
        rows.append(",".join(f))
    _write_det(seq, rows)
    assert _track(probe, seq)["mota"] == pytest.approx(baseline["mota"])
    out = probe.path("p")
    probe.refused(
        "track", seq, *TRACK, "--score-scale", "probability", "--out", out, names=["score"]
    )


def test_mot07_detections_beyond_the_sequence(probe: Probe, mot_seq: Path, baseline: dict) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    _write_det(seq, [*_det_rows(seq), "40,-1,500,158,30,70,50,-1,-1,-1"])
    m = _track(probe, seq)
    assert m["frames"] == 12 and m["mota"] == pytest.approx(baseline["mota"])


def test_mot08_nan_in_gt(probe: Probe, mot_seq: Path) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    gt = (seq / "gt" / "gt.txt").read_text().splitlines()
    gt[4] = "2,9,nan,158,31,75,1,-1,-1,0"
    (seq / "gt" / "gt.txt").write_text("\n".join(gt) + "\n")
    probe.refused("track", seq, *TRACK, "--out", probe.path("o"), names=["gt.txt:5"])


def test_mot09_duplicate_gt_row(probe: Probe, mot_seq: Path, baseline: dict) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    gt = (seq / "gt" / "gt.txt").read_text().splitlines()
    (seq / "gt" / "gt.txt").write_text("\n".join(gt + gt[:1]) + "\n")
    n = len(gt) + 1
    probe.refused(
        "track", seq, *TRACK, "--out", probe.path("o"), names=[f"gt.txt:{n}", "second box"]
    )


def test_mot10_empty_gt_txt(probe: Probe, mot_seq: Path) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    (seq / "gt" / "gt.txt").write_text("")
    r = probe.run("track", seq, *TRACK, "--out", probe.path("o"))
    if r.rc == 0:  # no truth: no accuracy figures, never MOTA -37
        m = strict_json(probe.path("o") / "metrics.json")
        assert "mota" not in m or m["mota"] is None, m
    else:
        assert r.rc == 2 and "gt.txt" in r.err and r.err.count("\n") == 1, r.err


def test_mot11_ids_beyond_int64(probe: Probe, mot_seq: Path) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    gt = []
    for r in (seq / "gt" / "gt.txt").read_text().splitlines():
        f = r.split(",")
        f[1] = str(int(f[1]) + 10**20)
        gt.append(",".join(f))
    (seq / "gt" / "gt.txt").write_text("\n".join(gt) + "\n")
    probe.refused("track", seq, *TRACK, "--out", probe.path("o"), names=["gt.txt:1"])


SEQINFO_BAD = {
    "frameRate text": ("frameRate=7", "frameRate=fast"),
    "frameRate 0": ("frameRate=7", "frameRate=0"),
    "frameRate -7": ("frameRate=7", "frameRate=-7"),
    "frameRate nan": ("frameRate=7", "frameRate=nan"),
    "no section": ("[Sequence]", ""),
    "other section": ("[Sequence]", "[Seq]"),
    "imDir missing": ("imDir=img1", "imDir=frames"),
    "imDir absolute": ("imDir=img1", "imDir=/etc"),
    "imDir outside": ("imDir=img1", "imDir=../.."),
}


@pytest.mark.parametrize("case", list(SEQINFO_BAD))
def test_mot12_bad_seqinfo(probe: Probe, mot_seq: Path, case: str) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    old, new = SEQINFO_BAD[case]
    ini = seq / "seqinfo.ini"
    ini.write_text(ini.read_text().replace(old, new))
    probe.refused("track", seq, *TRACK, "--out", probe.path("o"), names=["seqinfo.ini"])


def test_mot13_framerate_inf(probe: Probe, mot_seq: Path) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    ini = seq / "seqinfo.ini"
    ini.write_text(ini.read_text().replace("frameRate=7", "frameRate=inf"))
    probe.refused("track", seq, *TRACK, "--out", probe.path("o"), names=["frameRate"])


def _bad_frames(m: dict) -> dict[str, str]:
    return {Path(b["name"]).name: b["reason"] for b in m["meta"]["bad_frames"]}


def test_mot14_truncated_jpeg_frame_is_named(probe: Probe, mot_seq: Path) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    p = seq / "img1" / "000010.jpg"
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 3])
    m = _track(probe, seq)
    assert m["bad_frames"] == 1 and "truncated" in _bad_frames(m)["000010.jpg"]


def test_mot15_zero_byte_frame_is_named(probe: Probe, mot_seq: Path) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    (seq / "img1" / "000004.jpg").write_bytes(b"")
    (seq / "img1" / "000005.jpg").write_bytes(png_bomb())
    m = _track(probe, seq)
    assert m["bad_frames"] == 2 and {"000004.jpg", "000005.jpg"} <= set(_bad_frames(m))


def test_mot16_mixed_sizes_gray16_rgba_no_images(probe: Probe, mot_seq: Path) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    img = cv2.imread(str(seq / "img1" / "000003.jpg"))
    cv2.imwrite(str(seq / "img1" / "000003.jpg"), cv2.resize(img, (384, 288)))
    m = _track(probe, seq)
    assert "000003.jpg" in _bad_frames(m) and "size" in _bad_frames(m)["000003.jpg"]
    for name, im in {
        "gray16": cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.uint16) * 257,
        "rgba": cv2.cvtColor(img, cv2.COLOR_BGR2BGRA),
    }.items():
        d = probe.path(name)
        d.mkdir()
        for k in range(3):
            cv2.imwrite(str(d / f"f{k}.png"), im)
        assert (
            probe.runs("track", d, "--frame-every", "0", "--quiet", "--out", d.with_suffix(".o"))[
                "frames"
            ]
            == 3
        )
    shutil.rmtree(seq / "img1")
    (seq / "img1").mkdir()
    probe.refused("track", seq, *TRACK, "--out", probe.path("x"), names=["no images"])


@pytest.mark.parametrize(
    "args",
    [
        ("--detector", "yolo9000"),
        ("--detector", "onnx:missing.onnx"),
        ("--detector", "gt-noise", "--miss", "2"),
        ("--detector", "gt-noise", "--miss", "-0.1"),
        ("--detector", "gt-noise", "--jitter", "-1"),
        ("--detector", "gt-noise", "--fp", "-2"),
    ],
)
def test_mot17_bad_detector_and_gt_noise_args(probe: Probe, args: tuple[str, ...]) -> None:
    probe.refused(
        "track", *args, "--quiet", "--out", probe.path("o"), names=[args[-1].removeprefix("onnx:")]
    )


def test_mot18_jitter_nan(probe: Probe) -> None:
    probe.refused(
        "track",
        "--detector",
        "gt-noise",
        "--jitter",
        "nan",
        "--out",
        probe.path("o"),
        names=["--jitter"],
    )


def test_mot19_fp_1e12(probe: Probe) -> None:
    probe.refused(
        "track", "--detector", "gt-noise", "--fp", "1e12", "--out", probe.path("o"), names=["--fp"]
    )


def test_mot20_100k_boxes_per_frame_are_capped(probe: Probe, mot_seq: Path) -> None:
    seq = fresh_mot(mot_seq, probe.tmp)
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 700, (100_000, 2))
    many = [
        f"1,-1,{x:.1f},{y:.1f},20,40,{s:.3f},-1,-1,-1"
        for (x, y), s in zip(xy, rng.uniform(0, 1, len(xy)), strict=True)
    ]
    _write_det(seq, many + _det_rows(seq))
    m = _track(probe, seq)
    # boxes below the image (y > 576) and exact duplicates (0.1 px grid) are dropped first;
    # of the rest the 2000 best-scored are kept
    dropped = ("detections_over_cap", "detections_outside_image", "duplicate_detections")
    assert m["detections_over_cap"] > 70_000
    assert sum(m[k] for k in dropped) == 100_000 + 3 - 2000


def test_mot21_20000_frames_of_churn_keep_memory_flat() -> None:
    trk = MultiObjectTracker(TrackerConfig(max_age=5))
    rng = np.random.default_rng(0)
    live = []
    for _ in range(20_000):
        xy = rng.uniform(0, 600, (3, 2))
        trk.update(Detections(np.hstack([xy, xy + 30]), rng.uniform(0.5, 1, 3)))
        live.append(len(trk._tracks) if hasattr(trk, "_tracks") else 0)
    assert max(live) <= 3 * 7, max(live)


def test_mot22_detections_and_tracker_api_misuse() -> None:
    trk = MultiObjectTracker()
    bad = [
        lambda: Detections(np.full((2, 4), np.nan)),
        lambda: Detections(np.zeros((2, 3))),
        lambda: Detections([[10, 10, 5, 5]]),
        lambda: Detections(np.zeros((2, 4)), score=np.ones(3)),
        lambda: Detections(np.zeros((2, 4)), class_id=[0.5, 1.5]),
        lambda: Detections([["a", "b", "c", "d"]]),
        lambda: Detections(np.zeros((1, 4)), mask=np.zeros((2, 8, 8), bool)),
        lambda: trk.update(np.zeros((2, 4))),
        lambda: trk.update(Detections(np.zeros((1, 4))), image=np.zeros((5,), np.uint8)),
        lambda: TrackerConfig(max_detections=0),
    ]
    for i, fn in enumerate(bad):
        api_error(fn) if i != 7 else api_error(fn, "detections")


def test_mot23_scores_and_match_iou_out_of_range() -> None:
    trk = MultiObjectTracker()
    for s in (5.0, -1.0):  # the quantile scale takes any score
        assert trk.update(Detections(np.array([[0, 0, 10, 10.0]]), score=[s])) is not None
    for bad in (float("nan"), 5.0):
        api_error(lambda b=bad: TrackerConfig(match_iou=b), "match_iou")
    p = MultiObjectTracker(TrackerConfig(score_scale="probability"))
    api_error(lambda: p.update(Detections(np.array([[0, 0, 10, 10.0]]), score=[5.0])), "score")


def test_mot24_float64_image_to_the_tracker() -> None:
    trk = MultiObjectTracker()
    det = Detections(np.array([[10, 10, 40, 60.0]]))
    api_error(lambda: trk.update(det, image=np.zeros((100, 100, 3))), "image")


# ---- Drone -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def facade_photos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tests.conftest import need_dataset

    src = need_dataset("cmp_facade") / "base"
    d = tmp_path_factory.mktemp("facade") / "photos"
    d.mkdir()
    for p in sorted(src.glob("*.jpg"))[:3]:
        shutil.copy(p, d / p.name)
    return d


def test_drn01_no_distance_writes_null_not_nan(probe: Probe, facade_photos: Path) -> None:
    out = probe.path("o")
    m = probe.runs("drone", facade_photos, "--quiet", "--out", out)
    assert m["frames"] == 3
    for line in (out / "detections.jsonl").read_text().splitlines():
        strict_json_line(line)


def strict_json_line(line: str) -> object:
    import json

    def bad(t: str) -> object:
        raise AssertionError(f"non-strict JSON {t} in {line[:200]}")

    return json.loads(line, parse_constant=bad)


@pytest.mark.parametrize("value", ["nan", "inf", "-5", "0"])
def test_drn02_distance_nan_inf(probe: Probe, facade_photos: Path, value: str) -> None:
    probe.refused(
        "drone", facade_photos, "--distance", value, "--out", probe.path("o"), names=["--distance"]
    )


@pytest.mark.parametrize("value", ["0", "-3"])
def test_drn03_frames_0_and_negative(probe: Probe, value: str) -> None:
    probe.refused("drone", "--frames", value, "--out", probe.path("o"), names=["--frames"])


def test_drn04_k_0_and_no_detector_never_proceed(probe: Probe) -> None:
    probe.refused("drone", "--frames", "2", "--k", "0", "--out", probe.path("o"), names=["--k"])
    out = probe.path("n")
    r = probe.run("drone", "--frames", "2", "--person", "none", "--quiet", "--out", out)
    if r.rc == 0:
        assert strict_json(out / "metrics.json")["proceed"] == 0
    else:
        assert r.rc == 2 and "detector" in r.err, r.err


def test_drn05_person_threshold_nan(probe: Probe) -> None:
    probe.refused(
        "drone", "--person-threshold", "nan", "--out", probe.path("o"), names=["--person-threshold"]
    )


def test_drn06_references_negative(probe: Probe) -> None:
    probe.refused("drone", "--references", "-1", "--out", probe.path("o"), names=["--references"])


def test_drn07_bad_person_and_camera(probe: Probe) -> None:
    probe.refused("drone", "--person", "yeti", "--out", probe.path("o"), names=["yeti"])
    probe.refused(
        "drone", "--camera", probe.path("none.yaml"), "--out", probe.path("o"), names=["none.yaml"]
    )


def test_drn08_folder_of_mixed_sizes(probe: Probe, facade_photos: Path) -> None:
    d = probe.path("mixed")
    shutil.copytree(facade_photos, d)
    first = sorted(d.glob("*.jpg"))[0]
    cv2.imwrite(str(d / "small.jpg"), cv2.resize(cv2.imread(str(first)), (200, 150)))
    (d / "broken.jpg").write_bytes(b"broken")
    m = probe.runs("drone", d, "--distance", "8", "--quiet", "--out", probe.path("o"))
    assert m["frames"] == 4 and m["bad_frames"] == 1  # every size processed at its own size


def test_drn09_camera_yaml_of_another_size(probe: Probe, facade_photos: Path) -> None:
    from robopercept.camera import PinholeCamera, save_camera

    cam = save_camera(
        PinholeCamera(np.array([[500.0, 0, 160], [0, 500, 120], [0, 0, 1]]), size=(320, 240)),
        probe.path("cam.yaml"),
    )
    probe.refused(
        "drone",
        facade_photos,
        "--camera",
        cam,
        "--distance",
        "8",
        "--out",
        probe.path("o"),
        names=["320x240"],
    )
