"""Probe replay, area "Output dir" (OUT, 11 cases): where results go — a file, an unwritable
or full disk, an input folder, an interrupted or concurrent run — and whether what is written
is strict JSON with a report whose references exist."""

from __future__ import annotations

import hashlib
import html.parser
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from tests.probe._harness import Probe, strict_json

from robopercept.core.rundir import MARKER

SIM = ("sim", "--steps", "20", "--image-every", "0", "--no-pinhole", "--quiet")


def _hashes(d: Path) -> dict[str, str]:
    return {
        p.relative_to(d).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(d.rglob("*"))
        if p.is_file()
    }


def _leftovers(parent: Path) -> list[str]:
    return [p.name for p in parent.iterdir() if p.name.endswith((".partial", ".old", ".tmp"))]


def test_out01_out_is_a_file_or_under_one(probe: Probe) -> None:
    f = probe.path("f")
    f.write_text("mine\n")
    for cmd in (SIM, ("calibrate", "--quiet"), ("track", "--quiet"), ("drone", "--quiet")):
        probe.refused(*cmd, "--out", f, names=[str(f), "not a directory"])
        probe.refused(*cmd, "--out", f / "sub", names=[str(f), "is a file"])
    assert f.read_text() == "mine\n"


def test_out02_out_not_writable(probe: Probe) -> None:
    # the probe ran as uid 65534; this machine's interpreter is not readable by that uid, and
    # root may write anywhere except a kernel file system like /sys (EPERM even for root)
    probe.refused(*SIM, "--out", "/sys/robopercept-probe/run", names=["cannot write"])


def test_out03_disk_full_leaves_no_partial_run(probe: Probe) -> None:
    def small_disk() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes then fail with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (40 * 1024, 40 * 1024))

    out = probe.path("run")
    r = probe.sub(
        "sim", "--steps", "60", "--image-every", "5", "--quiet", "--out", out, preexec=small_disk
    )
    assert r.rc == 2 and r.err.count("\n") == 1 and "Traceback" not in r.err, r.err
    assert "too large" in r.err.lower() or "no space" in r.err.lower(), r.err
    assert not out.exists() and _leftovers(probe.tmp) == []


def test_out04_calibrate_out_into_its_image_folder(probe: Probe) -> None:
    imgs = probe.path("imgs")
    imgs.mkdir()
    cv2.imwrite(str(imgs / "a.png"), np.zeros((48, 64), np.uint8))
    probe.refused("calibrate", imgs, "--out", imgs, "--quiet", names=["contains the input"])
    probe.refused("calibrate", imgs, "--out", imgs / "res", "--quiet", names=["inside the input"])
    assert os.listdir(imgs) == ["a.png"]


def test_out05_slam_out_equal_to_its_input_run(probe: Probe) -> None:
    r = probe.path("r")
    assert probe.run(*SIM, "--out", r).rc == 0
    before = _hashes(r)
    probe.refused(
        "slam", r, "--method", "ekf-slam", "--out", r, "--quiet", names=["contains the input"]
    )
    assert _hashes(r) == before
    probe.runs("slam", r, "--method", "ekf-slam", "--out", probe.path("s"), "--quiet")


def test_out06_sigint_while_writing_keeps_one_complete_run(probe: Probe) -> None:
    out = probe.path("run")
    assert probe.run(*SIM, "--seed", "1", "--out", out).rc == 0
    old = _hashes(out)
    for delay in (0.3, 0.9, 1.6):
        p = subprocess.Popen(
            [sys.executable, "-m", "robopercept.cli", *SIM, "--seed", "2", "--out", str(out)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=120)
        now = _hashes(out)
        seeds = {
            json.loads((out / "meta.json").read_text())["seed"],
            strict_json(out / "metrics.json")["meta"]["seed"],
        }
        assert (out / MARKER).is_file() and (now == old or seeds == {2}), (delay, seeds)
        assert _leftovers(probe.tmp) == []
    slam = probe.path("s")
    assert probe.run("slam", out, "--method", "ekf-slam", "--out", slam, "--quiet").rc == 0


def test_out07_rerun_with_fewer_frames_leaves_nothing_stale(probe: Probe) -> None:
    out = probe.path("r")
    assert (
        probe.run(
            "sim", "--steps", "60", "--image-every", "5", "--no-pinhole", "--quiet", "--out", out
        ).rc
        == 0
    )
    n60 = len(list(out.rglob("*.png")))
    assert (
        probe.run(
            "sim", "--steps", "30", "--image-every", "5", "--no-pinhole", "--quiet", "--out", out
        ).rc
        == 0
    )
    n30 = len(list(out.rglob("*.png")))
    assert n30 < n60 and strict_json(out / "metrics.json")["meta"]["steps"] == 30


def test_out08_two_runs_on_one_out(probe: Probe) -> None:
    out = probe.path("r")
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "robopercept.cli",
            "sim",
            "--steps",
            "400",
            "--image-every",
            "0",
            "--no-pinhole",
            "--quiet",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        t0 = time.time()
        while not any(q.name.endswith(".partial") for q in probe.tmp.iterdir()):
            assert time.time() - t0 < 60 and p.poll() is None, "the first run never started"
            time.sleep(0.05)
        probe.refused(*SIM, "--out", out, names=["another robopercept run"])
    finally:
        p.communicate(timeout=300)
    assert p.returncode == 0 and strict_json(out / "metrics.json")["meta"]["steps"] == 400


class _Refs(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for k, v in attrs:
            if k in ("src", "href") and v and not v.startswith(("data:", "http", "#")):
                self.refs.append(v)


def _runs(probe: Probe) -> list[Path]:
    outs = []
    for name, args in {
        "sim": SIM,
        "slam": ("slam", "--steps", "40", "--quiet"),
        "track": ("track", "--quiet"),
        "drone": ("drone", "--frames", "3", "--quiet"),
        "calibrate": ("calibrate", "--views", "6", "--quiet"),
    }.items():
        out = probe.path(name)
        assert probe.run(*args, "--out", out).rc == 0, name
        outs.append(out)
    return outs


def test_out09_out10_json_strict_and_report_references_exist(probe: Probe) -> None:
    """OUT-09 (metrics/meta.json strict) and OUT-10 (report.html references) on five runs."""
    for out in _runs(probe):
        for j in out.rglob("*.json"):
            strict_json(j)
        parser = _Refs()
        parser.feed((out / "report.html").read_text(encoding="utf-8"))
        for ref in parser.refs:
            assert (out / ref).is_file(), (out.name, ref)


def test_out11_detections_jsonl_is_strict(probe: Probe) -> None:
    from tests.conftest import need_dataset

    facade = need_dataset("cmp_facade") / "base"
    imgs = probe.path("imgs")
    imgs.mkdir()
    for p in sorted(facade.glob("*.jpg"))[:3]:
        (imgs / p.name).write_bytes(p.read_bytes())
    for extra in ((), ("--distance", "8")):
        out = probe.path(f"d{len(extra)}")
        assert probe.run("drone", imgs, *extra, "--quiet", "--out", out).rc == 0
        lines = (out / "detections.jsonl").read_text().splitlines()
        assert len(lines) == 3
        for line in lines:
            json.loads(line, parse_constant=lambda t: (_ for _ in ()).throw(AssertionError(t)))
