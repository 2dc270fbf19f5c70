"""Run directories that cannot mix (reliability D2, D5, D6, D19, D32, D33): staged runs,
refused outputs, inputs never touched."""

from __future__ import annotations

import fcntl
import json
import os

import cv2
import numpy as np
import pytest

from robopercept.cli.main import main
from robopercept.core.rundir import MARKER, run_directory
from robopercept.errors import InvalidInputError


def _listing(p):
    return sorted(str(f.relative_to(p)) for f in p.rglob("*"))


def test_a_run_is_swapped_in_whole_and_an_interrupted_one_changes_nothing(tmp_path) -> None:
    out = tmp_path / "run"
    with run_directory(out) as stage:
        (stage / "a.txt").write_text("first")
        (stage / "b.txt").write_text("first")
        assert not out.exists()  # nothing visible until complete
    assert (out / MARKER).exists() and (out / "a.txt").read_text() == "first"
    with pytest.raises(KeyboardInterrupt), run_directory(out) as stage:
        (stage / "a.txt").write_text("second")
        raise KeyboardInterrupt  # Ctrl-C half way
    assert (out / "a.txt").read_text() == "first" and (out / "b.txt").exists()
    with run_directory(out) as stage:  # a re-run with fewer outputs leaves no stale file
        (stage / "a.txt").write_text("third")
    assert _listing(out) == [MARKER, "a.txt"]
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.endswith((".partial", ".old"))]
    assert leftovers == []


def test_refused_outputs(tmp_path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InvalidInputError, match="not a directory"), run_directory(f):
        pass
    with pytest.raises(InvalidInputError, match="is a file"), run_directory(f / "sub"):
        pass
    mine = tmp_path / "photos"
    mine.mkdir()
    (mine / "holiday.jpg").write_bytes(b"\xff\xd8")
    with pytest.raises(InvalidInputError, match="not a robopercept run"), run_directory(mine):
        pass
    assert (mine / "holiday.jpg").exists()
    with (
        pytest.raises(InvalidInputError, match="contains the input"),
        run_directory(tmp_path, inputs=[mine / "holiday.jpg"]),
    ):
        pass


def test_a_second_run_on_the_same_out_is_refused(tmp_path) -> None:
    out = tmp_path / "busy"
    with open(tmp_path / ".busy.lock", "w") as lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
        with pytest.raises(InvalidInputError, match="another robopercept run"), run_directory(out):
            pass
    with run_directory(out) as stage:  # free again
        (stage / "x").write_text("ok")


def test_cli_never_overwrites_its_input(tmp_path, capsys) -> None:
    """D2: `slam r --out r` would overwrite the run's truth map; D32: `calibrate imgs --out
    imgs` would write PNGs among the views. Both refuse with one line and change nothing."""
    r = tmp_path / "r"
    assert (
        main(
            [
                "sim",
                "--steps",
                "30",
                "--image-every",
                "0",
                "--no-pinhole",
                "--out",
                str(r),
                "--quiet",
            ]
        )
        == 0
    )
    before = {p: p.read_bytes() for p in r.rglob("*") if p.is_file()}
    assert main(["slam", str(r), "--method", "ekf-slam", "--out", str(r), "--quiet"]) == 2
    assert "contains the input" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in r.rglob("*") if p.is_file()} == before
    imgs = tmp_path / "imgs"
    imgs.mkdir()
    cv2.imwrite(str(imgs / "a.png"), np.zeros((48, 64), np.uint8))
    assert main(["calibrate", str(imgs), "--out", str(imgs), "--quiet"]) == 2
    assert os.listdir(imgs) == ["a.png"]


def test_cli_output_and_option_errors_are_one_line(tmp_path, capsys) -> None:
    """D19, D21, D22: a file as --out, --seed -1, --rate 0/inf, NaN thresholds."""
    f = tmp_path / "f"
    f.write_text("x")
    for args in (
        ["sim", "--steps", "5", "--out", str(f)],
        ["sim", "--steps", "5", "--out", str(f / "sub")],
        ["sim", "--seed", "-1", "--out", str(tmp_path / "a")],
        ["sim", "--rate", "0", "--out", str(tmp_path / "a")],
        ["sim", "--rate", "inf", "--out", str(tmp_path / "a")],
        ["drone", "--person-threshold", "nan", "--out", str(tmp_path / "a")],
        ["drone", "--distance", "inf", "--out", str(tmp_path / "a")],
        ["drone", "--frames", "0", "--out", str(tmp_path / "a")],
        ["track", "--jitter", "nan", "--out", str(tmp_path / "a")],
        ["slam", "--particles", "100000000", "--out", str(tmp_path / "a")],
    ):
        assert main(args) == 2, args
        err = capsys.readouterr().err.strip()
        assert "Traceback" not in err and err, args
    assert not (tmp_path / "a").exists()


def test_rerun_leaves_no_stale_frames(tmp_path) -> None:
    """D6: `track --frame-every 1` then `--frame-every 5` keeps only the second run's frames."""
    out = tmp_path / "t"
    assert main(["track", "--frame-every", "1", "--out", str(out), "--quiet"]) == 0
    n1 = len(list((out / "frames").iterdir()))
    assert main(["track", "--frame-every", "5", "--out", str(out), "--quiet"]) == 0
    n5 = len(list((out / "frames").iterdir()))
    assert n1 > 4 * n5 > 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["meta"]["command"] == "track"


def test_disk_full_is_one_line_and_leaves_no_partial_run(tmp_path, capsys, monkeypatch) -> None:
    """D20: the environment failing mid-run (here: no space on fsync) is a one-line error, exit
    2, and neither a half run nor a staging directory is left behind."""
    import errno

    import robopercept.core.atomic as atomic

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "fsync", full)
    out = tmp_path / "s"
    assert main(["sim", "--steps", "5", "--image-every", "0", "--out", str(out), "--quiet"]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert (
        not out.exists()
        and [p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")] == []
    )
