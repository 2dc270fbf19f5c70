"""Probe replay, areas "MRCLAM" (MRC, 15 cases) and "Victoria Park" (VP, 6): the real logs with
one file damaged at a time, read through `robopercept slam` as a user would (a short copy of
MRCLAM Dataset1 robot 1 keeps each run to about a second)."""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from tests.conftest import need_dataset
from tests.probe._harness import Probe, strict_json

SLAM = ("--method", "ekf-slam", "--quiet")
KEEP_S = 300.0  # seconds of robot 1 kept


@pytest.fixture(scope="session")
def mrclam_short(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """MRCLAM_Dataset1 with robot 1's files cut to the first 300 s (other robots dropped)."""
    src = need_dataset("mrclam") / "MRCLAM_Dataset1"
    dst = tmp_path_factory.mktemp("mrclam") / "MRCLAM_Dataset1"
    dst.mkdir()
    for name in ("Barcodes.dat", "Landmark_Groundtruth.dat"):
        shutil.copy(src / name, dst / name)
    for kind in ("Odometry", "Measurement", "Groundtruth"):
        lines = (src / f"Robot1_{kind}.dat").read_text().splitlines()
        body = [x for x in lines if x.strip() and not x.startswith("#")]
        t0 = float(body[0].split()[0])
        keep = [x for x in lines if x.startswith("#") or float(x.split()[0]) < t0 + KEEP_S]
        (dst / f"Robot1_{kind}.dat").write_text("\n".join(keep) + "\n")
    return dst


@pytest.fixture
def mr(probe: Probe, mrclam_short: Path) -> Path:
    d = probe.path("MRCLAM_Dataset1")
    shutil.copytree(mrclam_short, d)
    return d


@pytest.fixture(scope="session")
def mr_baseline(mrclam_short: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("mrbase") / "o"
    return Probe(out.parent).runs("slam", mrclam_short, *SLAM, "--out", out)


def _rows(p: Path) -> tuple[list[str], list[int]]:
    lines = p.read_text().splitlines()
    return lines, [i for i, x in enumerate(lines) if x.strip() and not x.startswith("#")]


def _slam_refused(probe: Probe, d: Path, *names: str) -> str:
    return probe.refused("slam", d, *SLAM, "--out", probe.path("o"), names=names)


def _slam(probe: Probe, d: Path, name: str = "o") -> dict:
    return probe.runs("slam", d, *SLAM, "--out", probe.path(name))


MALFORMED = ["short line", "text", "one row", "empty", "non-UTF-8", "truncated gz"]


@pytest.mark.parametrize("case", MALFORMED)
def test_mrc01_malformed_files_are_refused_with_file_and_line(
    probe: Probe, mr: Path, case: str
) -> None:
    odo = mr / "Robot1_Odometry.dat"
    lines, body = _rows(odo)
    if case == "short line":
        lines[body[10]] = "12.5 0.1"
        odo.write_text("\n".join(lines) + "\n")
        _slam_refused(probe, mr, f"Robot1_Odometry.dat:{body[10] + 1}")
    elif case == "text":
        lines[body[10]] = "12.5 fast 0.1"
        odo.write_text("\n".join(lines) + "\n")
        _slam_refused(probe, mr, f"Robot1_Odometry.dat:{body[10] + 1}")
    elif case == "one row":
        odo.write_text(lines[body[0]] + "\n")
        _slam_refused(probe, mr, "Robot1_Odometry.dat", "fewer than 2")
    elif case == "empty":
        odo.write_text("")
        _slam_refused(probe, mr, "Robot1_Odometry.dat")
    elif case == "non-UTF-8":
        odo.write_bytes(b"# \xff\xfe odometry\n" + odo.read_bytes())
        _slam_refused(probe, mr, "Robot1_Odometry.dat")
    else:
        data = gzip.compress(odo.read_bytes())
        odo.unlink()
        (mr / "Robot1_Odometry.dat.gz").write_bytes(data[: len(data) // 2])
        _slam_refused(probe, mr, "Robot1_Odometry.dat.gz", "gzip")


@pytest.mark.parametrize("case", ["CRLF"])
def test_mrc01b_crlf_files_read_the_same(
    probe: Probe, mr: Path, mr_baseline: dict, case: str
) -> None:
    for p in mr.glob("*.dat"):
        p.write_bytes(p.read_bytes().replace(b"\n", b"\r\n"))
    assert _slam(probe, mr)["ate_rmse_m"] == pytest.approx(mr_baseline["ate_rmse_m"])


@pytest.mark.parametrize("value", ["nan", "inf"])
def test_mrc02_odometry_nan_inf_named_by_row(probe: Probe, mr: Path, value: str) -> None:
    odo = mr / "Robot1_Odometry.dat"
    lines, body = _rows(odo)
    t = lines[body[40]].split()[0]
    lines[body[40]] = f"{t} {value} 0.0"
    odo.write_text("\n".join(lines) + "\n")
    _slam_refused(probe, mr, "Robot1_Odometry.dat", "row 41", "finite")


def test_mrc03_odometry_1e300(probe: Probe, mr: Path) -> None:
    odo = mr / "Robot1_Odometry.dat"
    lines, body = _rows(odo)
    t = lines[body[3]].split()[0]
    lines[body[3]] = f"{t} 1e300 1e300"
    odo.write_text("\n".join(lines) + "\n")
    _slam_refused(probe, mr, "Robot1_Odometry.dat", "row 4")


def test_mrc04_bad_sightings_are_dropped_and_counted(probe: Probe, mr: Path) -> None:
    meas = mr / "Robot1_Measurement.dat"
    lines, body = _rows(meas)
    t = [lines[i].split()[0] for i in body[:5]]
    lines[body[0]] = f"{t[0]} 72 nan 0.1"  # 72: a landmark's barcode in Dataset1
    lines[body[1]] = f"{t[1]} 72 -1.0 0.1"
    lines[body[2]] = f"{t[2]} 72 0.0 0.1"
    lines[body[4]] = f"{t[4]} 999 2.0 0.1"
    lines.insert(body[3] + 1, "nan 72 2.0 0.1")
    meas.write_text("\n".join(lines) + "\n")
    m = _slam(probe, mr)
    assert m["loader_invalid_measurements"] >= 3, m
    assert m["loader_unknown_barcode"] == 1


def test_mrc05_loader_counters_reach_metrics(mr_baseline: dict) -> None:
    for k in (
        "loader_unknown_barcode",
        "loader_robot_sightings",
        "loader_invalid_measurements",
        "loader_outside_time_range",
        "loader_measurements_out_of_order",
    ):
        assert isinstance(mr_baseline[k], int), k


def test_mrc06_duplicate_sightings_are_both_used(probe: Probe, mr: Path, mr_baseline: dict) -> None:
    meas = mr / "Robot1_Measurement.dat"
    lines, body = _rows(meas)
    bc = np.loadtxt(mr / "Barcodes.dat", comments="#")
    landmark_codes = {int(b) for subj, b in bc if subj > 5}
    k = next(i for i in body[20:] if int(float(lines[i].split()[1])) in landmark_codes)
    lines.insert(k + 1, lines[k])
    meas.write_text("\n".join(lines) + "\n")
    m = _slam(probe, mr)
    assert m["sightings"] == mr_baseline["sightings"] + 1
    assert m["ate_rmse_m"] == pytest.approx(mr_baseline["ate_rmse_m"], rel=0.1, abs=0.02)


@pytest.mark.parametrize("name", ["Robot1_Groundtruth.dat", "Landmark_Groundtruth.dat"])
def test_mrc07_nan_in_truth_is_refused(probe: Probe, mr: Path, name: str) -> None:
    p = mr / name
    lines, body = _rows(p)
    f = lines[body[2]].split()
    f[1] = "nan"
    lines[body[2]] = " ".join(f)
    p.write_text("\n".join(lines) + "\n")
    _slam_refused(probe, mr, name)


def test_mrc08_shifted_50hz_truth_time_is_rebuilt(
    probe: Probe, mr: Path, mr_baseline: dict
) -> None:
    gt = mr / "Robot1_Groundtruth.dat"
    lines, body = _rows(gt)
    for i in body:
        f = lines[i].split()
        f[0] = f"{float(f[0]) + 0.013:.3f}"
        lines[i] = " ".join(f)
    gt.write_text("\n".join(lines) + "\n")
    # documented: 50 Hz time columns are rebuilt from the row index
    assert _slam(probe, mr)["ate_rmse_m"] == pytest.approx(mr_baseline["ate_rmse_m"])


@pytest.mark.parametrize("extra", ["99 14", "7.5 14.7"])
def test_mrc09_duplicate_and_fractional_barcodes(probe: Probe, mr: Path, extra: str) -> None:
    bc = mr / "Barcodes.dat"
    bc.write_text(bc.read_text() + extra + "\n")
    _slam_refused(probe, mr, "Barcodes.dat")


def test_mrc10_landmark_truth_with_only_comments(probe: Probe, mr: Path) -> None:
    (mr / "Landmark_Groundtruth.dat").write_text("# Subject X Y\n# nothing else\n")
    _slam_refused(probe, mr, "Landmark_Groundtruth.dat", "no landmark rows")


@pytest.fixture
def raw6(probe: Probe) -> Path:
    src = need_dataset("mrclam") / "MRCLAM_Dataset6_raw"
    d = probe.path("MRCLAM_Dataset6_raw")
    d.mkdir()
    for p in src.iterdir():
        if p.name.startswith(("Barcodes", "Landmark", "Robot1_")):
            shutil.copy(p, d / p.name)
    return d


def _raw_odometry(d: Path) -> tuple[Path, list[str]]:
    p = next(d.glob("Robot1_Odometry.dat*"))
    text = (gzip.decompress(p.read_bytes()) if p.suffix == ".gz" else p.read_bytes()).decode()
    p.unlink()
    return d / "Robot1_Odometry.dat", text.splitlines()


@pytest.mark.parametrize("case", ["time jumps back", "duplicate stamps", "gap"])
def test_mrc11_raw_form_time_problems_are_counted(probe: Probe, raw6: Path, case: str) -> None:
    base = _slam(probe, raw6, "base")
    p, lines = _raw_odometry(raw6)
    body = [i for i, x in enumerate(lines) if x.strip() and not x.startswith("#")]
    rows = [lines[i].split() for i in body]
    mid = len(rows) // 2
    if case == "time jumps back":
        for r in rows[mid : mid + 500]:
            r[0] = f"{float(r[0]) - 100:.3f}"
    elif case == "duplicate stamps":
        for k in range(mid, mid + 500):
            rows[k][0] = rows[mid][0]
    else:
        for r in rows[mid:]:
            r[0] = f"{float(r[0]) + 1e5:.3f}"
    p.write_text("\n".join(" ".join(r) for r in rows) + "\n")
    r = probe.run("slam", raw6, *SLAM, "--out", probe.path("o"))
    if r.rc == 2:
        assert r.err.count("\n") == 1 and "Robot1_Odometry" in r.err, r.err
        return
    m = strict_json(probe.path("o") / "metrics.json")
    flagged = (
        m.get("loader_odometry_out_of_order", 0)
        + m.get("count_large_time_gaps", 0)
        + m.get("loader_odometry_duplicate_stamps", 0)
        + m.get("loader_odometry_gaps", 0)
    )
    assert flagged > 0, {k: v for k, v in m.items() if k.startswith(("loader", "count"))}
    assert m["ate_rmse_m"] < 3 * base["ate_rmse_m"] + 0.1, (m["ate_rmse_m"], base["ate_rmse_m"])


def test_mrc12_dataset1_swap_fix_follows_the_folder_name(probe: Probe, mrclam_short: Path) -> None:
    d = probe.path("renamed")
    shutil.copytree(mrclam_short, d)
    a = probe.runs("slam", mrclam_short, *SLAM, "--out", probe.path("a"))
    b = probe.runs("slam", d, *SLAM, "--out", probe.path("b"))
    # documented (README, the loader): Dataset1's swap is fixed only when the folder says so
    assert a["meta"].get("landmark_swap_fixed", True)
    assert a["landmark_rmse_m"] != b["landmark_rmse_m"]


@pytest.mark.parametrize(
    "args",
    [("--particles", "0"), ("--particles", "-5"), ("--robot", "9"), ("--steps", "0")],
)
def test_mrc13_bad_options_and_file_as_dataset(
    probe: Probe, mr: Path, args: tuple[str, str]
) -> None:
    target = () if args[0] == "--steps" else (mr,)
    probe.refused(
        "slam",
        *target,
        "--method",
        "mcl",
        *args,
        "--out",
        probe.path("o"),
        names=[args[0]] if args[0] != "--robot" else ["robot", "9"],
    )


def test_mrc13b_a_file_as_the_dataset(probe: Probe, mr: Path) -> None:
    probe.refused(
        "slam", mr / "Barcodes.dat", *SLAM, "--out", probe.path("o"), names=["Barcodes.dat"]
    )


def test_mrc14_particles_1e8(probe: Probe, mr: Path) -> None:
    probe.refused(
        "slam",
        mr,
        "--method",
        "fastslam1",
        "--particles",
        "100000000",
        "--out",
        probe.path("o"),
        names=["--particles"],
    )


def test_mrc15_steps_1(probe: Probe) -> None:
    probe.refused("slam", "--steps", "1", "--out", probe.path("o"), names=["--steps"])


# ---- Victoria Park -----------------------------------------------------------------------

VP_LINES = 1500


@pytest.fixture(scope="session")
def vp_short(tmp_path_factory: pytest.TempPathFactory) -> Path:
    src = need_dataset("victoria_park")
    d = tmp_path_factory.mktemp("vp") / "victoria_park"
    d.mkdir()
    lines = (src / "victoria_park.txt").read_text().splitlines()[:VP_LINES]
    (d / "victoria_park.txt").write_text("\n".join(lines) + "\n")
    for name in ("aa3_dr.mat", "aa3_gpsx.mat"):
        shutil.copy(src / name, d / name)
    return d


@pytest.fixture
def vp(probe: Probe, vp_short: Path) -> Path:
    d = probe.path("victoria_park")
    shutil.copytree(vp_short, d)
    return d


def _vp_edit(vp: Path, fn) -> None:
    p = vp / "victoria_park.txt"
    lines = p.read_text().splitlines()
    fn(lines)
    p.write_text("\n".join(lines) + "\n")


def _odometry_index(lines: list[str], k: int = 50) -> int:
    return [i for i, x in enumerate(lines) if x.startswith("ODOMETRY")][k]


VP_MALFORMED = {
    "short ODOMETRY": lambda ls: ls.__setitem__(_odometry_index(ls), "ODOMETRY 49 50 0.1"),
    "text ODOMETRY": lambda ls: ls.__setitem__(_odometry_index(ls), "ODOMETRY 49 50 x 0 0"),
    "unknown record": lambda ls: ls.insert(10, "GPS 1 2 3"),
    "short LANDMARK": lambda ls: ls.insert(_odometry_index(ls) + 1, "LANDMARK 50 5"),
    "empty": lambda ls: ls.clear(),
}


@pytest.mark.parametrize("case", [*VP_MALFORMED, "mat text", "mat truncated", "gps text", "no txt"])
def test_vp01_malformed_txt_and_mat_files(probe: Probe, vp: Path, case: str) -> None:
    if case in VP_MALFORMED:
        _vp_edit(vp, VP_MALFORMED[case])
        name = "victoria_park.txt"
    elif case == "mat text":
        (vp / "aa3_dr.mat").write_text("not a MATLAB file\n")
        name = "aa3_dr.mat"
    elif case == "mat truncated":
        b = (vp / "aa3_dr.mat").read_bytes()
        (vp / "aa3_dr.mat").write_bytes(b[: len(b) // 3])
        name = "aa3_dr.mat"
    elif case == "gps text":
        (vp / "aa3_gpsx.mat").write_text("nope\n")
        name = "aa3_gpsx.mat"
    else:
        (vp / "victoria_park.txt").unlink()
        name = "victoria_park"
    probe.refused("slam", vp, *SLAM, "--out", probe.path("o"), names=[name])


@pytest.mark.parametrize("value", ["nan", "inf", "1e300"])
def test_vp02_odometry_nan_inf_huge(probe: Probe, vp: Path, value: str) -> None:
    def edit(ls: list[str]) -> None:
        i = _odometry_index(ls)
        f = ls[i].split()
        f[3] = value
        ls[i] = " ".join(f)

    _vp_edit(vp, edit)
    probe.refused("slam", vp, *SLAM, "--out", probe.path("o"), names=["victoria_park.txt"])


@pytest.mark.parametrize("case", ["unknown pose", "chain break"])
def test_vp03_unknown_pose_and_chain_break(probe: Probe, vp: Path, case: str) -> None:
    def edit(ls: list[str]) -> None:
        i = _odometry_index(ls)
        f = ls[i].split()
        if case == "unknown pose":
            f[1], f[2] = "99999", "100000"
        else:
            f[1] = str(int(f[1]) + 7)
        ls[i] = " ".join(f)

    _vp_edit(vp, edit)
    probe.refused("slam", vp, *SLAM, "--out", probe.path("o"), names=["victoria_park.txt"])


def test_vp04_bad_landmark_records_are_dropped_and_counted(probe: Probe, vp: Path) -> None:
    base = probe.runs("slam", vp, *SLAM, "--out", probe.path("base"))

    def edit(ls: list[str]) -> None:
        i = _odometry_index(ls, 100)
        pose = ls[i].split()[2]
        bad = [f"LANDMARK {pose} 3 {v} 0.1 0.4 0 0.4" for v in ("nan", "inf", "1e300", "0")]
        bad += [f"LANDMARK {pose} -1 5.0 0.1 0.4 0 0.4", "LANDMARK 987654 3 5.0 0.1 0.4 0 0.4"]
        bad += [ls[j] for j in range(len(ls)) if ls[j].startswith("LANDMARK")][:1] * 50
        ls[i + 1 : i + 1] = bad

    _vp_edit(vp, edit)
    m = probe.runs("slam", vp, *SLAM, "--out", probe.path("o"))
    counted = {k: v for k, v in m.items() if k.startswith("loader_") and v}
    assert sum(counted.values()) >= 5, counted
    assert m["sightings"] >= base["sightings"]


@pytest.mark.parametrize("case", ["mat text", "one NaN speed", "time reversed"])
def test_vp05_dead_reckoning_mat_problems(probe: Probe, vp: Path, case: str) -> None:
    if case == "mat text":
        (vp / "aa3_dr.mat").write_text("time speed steering\n1 2 3\n")
    else:
        z = scipy.io.loadmat(vp / "aa3_dr.mat")
        keys = {k: np.asarray(z[k]).ravel() for k in ("time", "speed", "steering")}
        if case == "one NaN speed":
            keys["speed"][100] = np.nan
        else:
            keys["time"] = keys["time"][::-1].copy()
        scipy.io.savemat(vp / "aa3_dr.mat", keys)
    probe.refused("slam", vp, *SLAM, "--out", probe.path("o"), names=["aa3_dr.mat"])


def test_vp06_gps_all_nan(probe: Probe, vp: Path) -> None:
    z = scipy.io.loadmat(vp / "aa3_gpsx.mat")
    keys = {k: np.asarray(z[k]).ravel() for k in z if not k.startswith("__")}
    keys["Lo_m"] = np.full_like(keys["Lo_m"], np.nan)
    scipy.io.savemat(vp / "aa3_gpsx.mat", keys)
    probe.refused("slam", vp, *SLAM, "--out", probe.path("o"), names=["aa3_gpsx.mat"])
