"""Probe replay, areas "Sim / YAML" (SIM, 10 cases) and "Sim runs as input" (RUN, 8): world
files and `sim` options, then a simulated run's files damaged one at a time before `slam` and
`range` read them back."""

from __future__ import annotations

import io
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from tests.probe._harness import Probe, copy_tree
from tests.sim.test_world import ROOM as WORLD_ROOM

ROOM = WORLD_ROOM + "landmarks:\n  - {id: 1, xy: [2.0, 2.0]}\n"
SIM = ("--steps", "10", "--image-every", "0", "--no-pinhole", "--quiet")

MALFORMED_WORLDS = {
    "syntax": "name: x\nwalls: [\n",
    "not a mapping": "- 1\n- 2\n",
    "empty": "",
    "unknown key": ROOM + "colour: red\n",
    "misspelt key": ROOM.replace("ceiling_height", "ceiling_hieght"),
    "no name": ROOM.replace("name: square\n", ""),
    "wall height": ROOM.replace("height: 2.5}", "height: -1}"),
    "wall points": ROOM.replace("[[0, 0], [4, 0]", "[[0], [4, 0]"),
    "start in wall": ROOM.replace("start: [1.0, 1.0, 0.0]", "start: [0.0, 0.0, 0.0]"),
    "waypoint outside": ROOM.replace("[[3, 1], [3, 3]]", "[[3, 1], [30, 3]]"),
    "duplicate landmark": ROOM + "  - {id: 1, xy: [3.0, 3.0]}\n",
    "landmark xy text": ROOM.replace("xy: [2.0, 2.0]", "xy: here"),
    "binary": "\x00\x01\x02name",
    "list as number": ROOM.replace("ceiling_height: 2.5", "ceiling_height: [2.5]"),
    "tab indentation": ROOM.replace("  - {points", "\t- {points"),
}


@pytest.mark.parametrize("case", list(MALFORMED_WORLDS))
def test_sim01_malformed_world_yaml(probe: Probe, case: str) -> None:
    w = probe.path("w.yaml")
    w.write_text(MALFORMED_WORLDS[case])
    probe.refused("sim", w, *SIM, "--out", probe.path("o"), names=["w.yaml"])


def test_sim02_world_without_robot(probe: Probe) -> None:
    w = probe.path("w.yaml")
    w.write_text(ROOM.split("robot:")[0])
    probe.refused("sim", w, *SIM, "--out", probe.path("o"), names=["w.yaml", "robot"])


def test_sim03_landmark_id_1e23(probe: Probe) -> None:
    w = probe.path("w.yaml")
    w.write_text(ROOM.replace("id: 1,", "id: 100000000000000000000000,"))
    probe.refused("sim", w, *SIM, "--out", probe.path("o"), names=["w.yaml", "id"])


def test_sim04_landmark_id_minus_1(probe: Probe) -> None:
    w = probe.path("w.yaml")
    w.write_text(ROOM.replace("id: 1,", "id: -1,"))
    probe.refused("sim", w, *SIM, "--out", probe.path("o"), names=["w.yaml", "-1"])


def test_sim05_alias_bomb_is_refused_at_once(probe: Probe) -> None:
    lines = ["a0: &a0 [1, 2, 3, 4, 5, 6, 7, 8, 9]"]
    for i in range(1, 9):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    w = probe.path("w.yaml")
    w.write_text(ROOM + "\n".join(lines) + "\n")
    t = time.perf_counter()
    probe.refused("sim", w, *SIM, "--out", probe.path("o"), names=["aliases"])
    assert time.perf_counter() - t < 5


@pytest.mark.parametrize(
    "args",
    [("--steps", "0"), ("--rate", "nan"), ("--rate", "-10"), ("--rate", "0"), ("--rate", "inf")],
)
def test_sim06_sim07_bad_steps_and_rates(probe: Probe, args: tuple[str, str]) -> None:
    """SIM-06 (--steps 0, --rate nan/-10) and SIM-07 (--rate 0 / inf, D22)."""
    probe.refused("sim", *args, "--out", probe.path("o"), names=[args[0]])


def test_sim06b_unknown_scenario(probe: Probe) -> None:
    probe.refused("sim", "moonbase", "--steps", "5", "--out", probe.path("o"), names=["moonbase"])


def test_sim08_rate_1e_minus_300(probe: Probe) -> None:
    probe.refused("sim", "--rate", "1e-300", "--out", probe.path("o"), names=["--rate"])


def test_sim09_steps_1e9(probe: Probe) -> None:
    probe.refused("sim", "--steps", "1000000000", "--out", probe.path("o"), names=["--steps"])


@pytest.mark.parametrize("cmd", ["sim", "track", "drone"])
def test_sim10_seed_minus_1(probe: Probe, cmd: str) -> None:
    probe.refused(cmd, "--seed", "-1", "--out", probe.path("o"), names=["--seed"])


# ---- simulated runs as input ------------------------------------------------------------


@pytest.fixture
def run(probe: Probe, sim_run: Path) -> Path:
    return copy_tree(sim_run, probe.path("run"))


def _slam(probe: Probe, run: Path, *names: str) -> str:
    return probe.refused(
        "slam", run, "--method", "ekf-slam", "--quiet", "--out", probe.path("s"), names=names
    )


MALFORMED_RUN_FILES = {
    "odometry.csv header": ("odometry.csv", lambda t: t.replace("t,v,w", "time,speed,turn", 1)),
    "odometry.csv short": ("odometry.csv", lambda t: t + "9.9,0.1\n"),
    "odometry.csv text": ("odometry.csv", lambda t: t + "9.9,a,b,c,d,e\n"),
    "measurements.csv header": ("measurements.csv", lambda t: "x" + t),
    "measurements.csv text": ("measurements.csv", lambda t: t + "0.5,1,far,0.1,1\n"),
    "landmarks.csv short": ("landmarks.csv", lambda t: t + "99,1.0\n"),
    "groundtruth.tum short": ("groundtruth.tum", lambda t: t + "9.9 1 2\n"),
    "groundtruth.tum text": ("groundtruth.tum", lambda t: t + "9.9 a b c d e f g\n"),
    "meta.json broken": ("meta.json", lambda t: t[: len(t) // 2]),
    "camera.yaml broken": ("camera.yaml", lambda t: "camera_matrix: [\n"),
}


@pytest.mark.parametrize("case", list(MALFORMED_RUN_FILES))
def test_run01_malformed_run_files(probe: Probe, run: Path, case: str) -> None:
    name, damage = MALFORMED_RUN_FILES[case]
    p = run / name
    p.write_text(damage(p.read_text()))
    cmd = ("range", run, "--train", run) if name == "camera.yaml" else None
    if cmd:
        probe.refused(*cmd, "--quiet", "--out", probe.path("o"), names=[name])
    else:
        _slam(probe, run, name)


def test_run02_meta_json_is_a_list(probe: Probe, run: Path) -> None:
    (run / "meta.json").write_text("[1, 2, 3]")
    _slam(probe, run, "meta.json", "object")


@pytest.mark.parametrize("case", ["duplicate line", "empty", "zero quaternion", "odometry NaN"])
def test_run03_tum_and_odometry_messages_name_the_problem(
    probe: Probe, run: Path, case: str
) -> None:
    gt = run / "groundtruth.tum"
    lines = gt.read_text().splitlines()
    if case == "duplicate line":
        gt.write_text("\n".join(lines[:5] + lines[4:]) + "\n")
        _slam(probe, run, "groundtruth.tum:6")
    elif case == "empty":
        gt.write_text("")
        _slam(probe, run, "groundtruth.tum")
    elif case == "zero quaternion":
        f = lines[3].split()
        f[4:8] = ["0", "0", "0", "0"]
        lines[3] = " ".join(f)
        gt.write_text("\n".join(lines) + "\n")
        _slam(probe, run, "groundtruth.tum:4", "quaternion")
    else:
        odo = run / "odometry.csv"
        rows = odo.read_text().splitlines()
        rows[5] = ",".join([rows[5].split(",")[0], "nan", *(["0"] * 4)])
        odo.write_text("\n".join(rows) + "\n")
        _slam(probe, run, "odometry.csv:6")


def test_run04_scans_npz_truncated_or_inconsistent(probe: Probe, run: Path) -> None:
    good = (run / "scans.npz").read_bytes()
    (run / "scans.npz").write_bytes(good[: len(good) // 2])
    _slam(probe, run, "scans.npz")
    with np.load(io.BytesIO(good)) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["stamp"] = arrays["stamp"][:2]
    np.savez(run / "scans.npz", **arrays)
    _slam(probe, run, "scans.npz")


def test_run05_zero_byte_panorama(probe: Probe, run: Path) -> None:
    pano = sorted((run / "images").glob("panorama_*.png"))[1]
    pano.write_bytes(b"")
    probe.refused(
        "range",
        run,
        "--train",
        run,
        "--quiet",
        "--out",
        probe.path("o"),
        names=[pano.name, "empty file"],
    )


def test_run06_panorama_of_another_size_and_empty_features(probe: Probe, run: Path) -> None:
    import cv2

    pano = sorted((run / "images").glob("panorama_*.png"))[2]
    img = cv2.imread(str(pano))
    cv2.imwrite(str(pano), cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2)))
    probe.refused(
        "range", run, "--train", run, "--quiet", "--out", probe.path("o"), names=[pano.name]
    )
    probe.refused("range", run, "--features", ",", "--out", probe.path("o"), names=["features"])


def test_run07_a_fly_by_run_as_slam_input(probe: Probe) -> None:
    r = probe.path("flyby")
    assert probe.run("sim", "facade", "--steps", "5", "--quiet", "--out", r).rc == 0
    r2 = probe.run("slam", r, "--method", "ekf-slam", "--quiet", "--out", probe.path("s"))
    # documented: a run without odometry or landmark sightings is refused, naming what lacks
    assert r2.rc == 2 and r2.err.count("\n") == 1 and "Traceback" not in r2.err, r2.err


def test_run08_bad_feature_no_npz_no_images(probe: Probe, run: Path) -> None:
    probe.refused(
        "range", run, "--train", run, "--features", "hog", "--out", probe.path("o"), names=["hog"]
    )
    shutil.rmtree(run / "images")
    probe.refused(
        "range", run, "--train", run, "--quiet", "--out", probe.path("o"), names=["image"]
    )
    (run / "scans.npz").unlink()
    _slam(probe, run, "scans.npz")
