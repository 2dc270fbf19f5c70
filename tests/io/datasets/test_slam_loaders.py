"""MRCLAM and Victoria Park loaders, SlamLog helpers, and malformed-file errors."""

from __future__ import annotations

import gzip
import shutil
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.errors import DatasetFormatError, InvalidInputError, ShapeError
from robopercept.eval.trajectory import absolute_trajectory_error
from robopercept.io.datasets.mrclam import load_mrclam, mrclam_robots
from robopercept.io.datasets.slamlog import (
    SlamLog,
    compose_odometry,
    integrate_velocity,
    odometry_between,
)
from robopercept.io.datasets.victoria_park import load_victoria_park
from robopercept.sim.motion import unicycle_step


def test_integrate_velocity_matches_stepping_the_unicycle() -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.03, 400))
    v, w = rng.uniform(0, 0.1, 400), rng.uniform(-0.5, 0.5, 400)
    start = np.array([1.0, -2.0, 0.3])
    out = integrate_velocity(t, v, w, start, t)
    p = start[None].copy()
    for i in range(1, 400):
        p = unicycle_step(p, v[i - 1], w[i - 1], t[i] - t[i - 1])
        assert np.allclose(out[i], p[0], atol=1e-12)


def test_odometry_round_trip_including_backwards_motion() -> None:
    rng = np.random.default_rng(1)
    poses = np.cumsum(rng.normal(0, 0.1, (100, 3)), axis=0)
    poses[:, 2] = np.angle(np.exp(1j * poses[:, 2]))
    od = odometry_between(poses)
    assert np.all(np.abs(od[:, 0]) <= np.pi / 2 + 1e-12) and np.any(od[:, 1] < 0)
    back = compose_odometry(poses[0], od)
    d = back - poses
    d[:, 2] = np.angle(np.exp(1j * d[:, 2]))
    assert np.max(np.abs(d)) < 1e-10


def test_slamlog_validates_shapes_and_order() -> None:
    with pytest.raises(ShapeError, match="odometry"):
        SlamLog("x", np.arange(3.0), np.zeros((3, 3)), [], [], np.zeros((0, 2)), np.zeros(3))
    with pytest.raises(InvalidInputError, match="decreasing at step 2"):
        SlamLog("x", np.array([0, 1, 0.5]), np.zeros((2, 3)), [], [], np.zeros((0, 2)), np.zeros(3))


@pytest.fixture(scope="module")
def mrclam1() -> Path:
    return need_dataset("mrclam") / "MRCLAM_Dataset1"


def test_mrclam_50hz_robot1(mrclam1: Path) -> None:
    assert mrclam_robots(mrclam1) == [1, 2, 3, 4, 5]
    log = load_mrclam(mrclam1, 1)
    assert log.meta["landmark_swap_fixed"] and log.meta["form"] == "50Hz"
    assert log.counters["robot_sightings"] == 952 and len(log.meas_id) == 4771
    assert set(np.unique(log.meas_id)) == set(range(6, 21))  # subjects, not barcodes
    dr = absolute_trajectory_error(log.dead_reckoning(), log.truth, "none")
    assert 4.5 < dr.rmse < 5.1  # dead reckoning from the commands drifts ~4.8 m
    # sightings agree with the ground-truth geometry (after the swap fix)
    pos = {i: k for k, i in enumerate(log.landmarks.ids)}
    m = log.landmarks.xy[[pos[i] for i in log.meas_id]]
    x = log.truth.poses[log.meas_step]
    r = np.hypot(*(m - x[:, :2]).T)
    assert np.median(np.abs(r - log.meas_z[:, 0])) < 0.08


def test_mrclam_swap_fix_can_be_turned_off(mrclam1: Path) -> None:
    on = load_mrclam(mrclam1, 1)
    off = load_mrclam(mrclam1, 1, fix_landmark_swap=False)
    a, b = on.landmarks.by_id(np.array([11, 17])).xy, off.landmarks.by_id(np.array([11, 17])).xy
    assert np.allclose(a, b[::-1]) and not off.meta["landmark_swap_fixed"]


def test_mrclam_raw_forms() -> None:
    root = need_dataset("mrclam")
    d6 = load_mrclam(root / "MRCLAM_Dataset6_raw", 1)
    assert d6.meta["form"] == "raw" and not d6.meta["landmark_swap_fixed"]
    # Robot1's Vicon track ends ~128 s before its odometry: the run is clipped to the truth
    assert d6.stamp[-1] == pytest.approx(d6.truth.stamp[-1])
    raw1 = load_mrclam(root / "MRCLAM_Dataset1_raw", 1)
    assert raw1.truth is None and len(raw1.meas_id) == 4771  # same sightings as the 50 Hz form


def test_mrclam_malformed_line_names_file_and_line(tmp_path: Path, mrclam1: Path) -> None:
    d = tmp_path / "MRCLAM_Dataset9"
    shutil.copytree(mrclam1, d)
    p = d / "Robot1_Measurement.dat"
    lines = p.read_text().splitlines()
    lines[41] = "12.5 14 abc 0.1"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetFormatError, match=r"Robot1_Measurement.dat:42: not a number"):
        load_mrclam(d, 1)
    g = d / "Robot2_Odometry.dat"
    with gzip.open(d / "Robot2_Odometry.dat.gz", "wt") as f:
        f.write("0 0 0\n0.02 0.1\n")
    g.unlink()
    with pytest.raises(DatasetFormatError, match=r"Robot2_Odometry.dat.gz:2: expected 3 fields"):
        load_mrclam(d, 2)
    with pytest.raises(InvalidInputError, match="robot: expected one of"):
        load_mrclam(d, 7)
    # reliability D14: a duplicate barcode (it made a robot a landmark) and a fractional one
    bc = d / "Barcodes.dat"
    original = bc.read_text()
    bc.write_text(original + "99 14\n")
    with pytest.raises(
        DatasetFormatError, match=r"Barcodes.dat: barcode 14 is listed more than once"
    ):
        load_mrclam(d, 1)
    bc.write_text(original + "7.5 99\n")
    with pytest.raises(DatasetFormatError, match=r"must be integers, got \[7.5, 99.0\]"):
        load_mrclam(d, 1)
    bc.write_text(original)
    odo = d / "Robot3_Odometry.dat"
    rows = odo.read_text().splitlines()
    first = next(i for i, r in enumerate(rows) if r.strip() and not r.startswith("#"))
    t = rows[first].split()[0]
    rows[first] = f"{t} 1e300 1e300"  # reliability D16
    odo.write_text("\n".join(rows) + "\n")
    with pytest.raises(
        DatasetFormatError, match=r"Robot3_Odometry.dat: odometry row 1 .* below 100"
    ):
        load_mrclam(d, 3)
    (d / "Landmark_Groundtruth.dat").write_text("# only a comment\n")  # D24
    with pytest.raises(DatasetFormatError, match=r"Landmark_Groundtruth.dat: no landmark rows"):
        load_mrclam(d, 1)


def test_victoria_park() -> None:
    root = need_dataset("victoria_park")
    log = load_victoria_park(root)
    assert log.steps == 6969 and len(log.meas_id) == 3640 and len(np.unique(log.meas_id)) == 151
    assert log.meta["path_m"] == pytest.approx(log.meta["path_dr_m"], abs=1.0)
    assert log.gps is not None and len(log.gps) > 3000
    # early on (before odometry drift) the dead reckoning sits on the GPS track
    from robopercept.eval.trajectory import umeyama

    g = log.gps[:50]
    p = log.dead_reckoning().interpolate(g[:, 0]).poses[:, :2]
    R, t, _ = umeyama(p, g[:, 1:])
    assert np.sqrt(np.mean(np.sum((p @ R.T + t - g[:, 1:]) ** 2, axis=1))) < 1.0


def test_victoria_park_malformed(tmp_path: Path) -> None:
    p = tmp_path / "victoria_park.txt"
    p.write_text("ODOMETRY 0 1 0.1 0 0 1 0 0 1 0 1\nLANDMARK 1 5 x 2 0.4 0 0.4\n")
    with pytest.raises(DatasetFormatError, match=r"victoria_park.txt:2: malformed LANDMARK"):
        load_victoria_park(p)
    p.write_text("ODOMETRY 0 1 0.1 0 0\nFOO 1 2\n")
    with pytest.raises(DatasetFormatError, match=r":2: unknown record 'FOO'"):
        load_victoria_park(p)
    # reliability D23: NaN / huge steps, an unknown pose, unreadable or broken .mat files
    for rec in ("ODOMETRY 0 1 nan 0 0", "ODOMETRY 0 1 inf 0 0", "ODOMETRY 0 1 1e300 0 0"):
        p.write_text(rec + "\n")
        with pytest.raises(
            DatasetFormatError, match=r"victoria_park.txt:1: ODOMETRY step must be finite"
        ):
            load_victoria_park(p)
    p.write_text("ODOMETRY 0 1 0.1 0 0\nODOMETRY 99999 2 0.1 0 0\n")
    with pytest.raises(DatasetFormatError, match="does not continue the chain"):
        load_victoria_park(p)
    import scipy.io

    p.write_text("ODOMETRY 0 1 0.1 0 0\nODOMETRY 1 2 0.1 0 0\n")
    (tmp_path / "aa3_dr.mat").write_text("not a MATLAB file\n")
    with pytest.raises(DatasetFormatError, match=r"aa3_dr.mat: not a readable MATLAB file"):
        load_victoria_park(p)
    t = np.arange(5.0) * 1000
    scipy.io.savemat(
        tmp_path / "aa3_dr.mat", {"time": t, "speed": [1, 1, np.nan, 1, 1], "steering": np.zeros(5)}
    )
    with pytest.raises(
        DatasetFormatError, match=r"aa3_dr.mat: dead reckoning has non-finite values"
    ):
        load_victoria_park(p)
    scipy.io.savemat(
        tmp_path / "aa3_dr.mat", {"time": t[::-1], "speed": np.ones(5), "steering": np.zeros(5)}
    )
    with pytest.raises(DatasetFormatError, match="time not increasing"):
        load_victoria_park(p)
    scipy.io.savemat(
        tmp_path / "aa3_dr.mat", {"time": t, "speed": np.ones(5), "steering": np.zeros(5)}
    )
    scipy.io.savemat(
        tmp_path / "aa3_gpsx.mat", {"timeGps": t, "Lo_m": np.full(5, np.nan), "La_m": np.zeros(5)}
    )
    with pytest.raises(DatasetFormatError, match=r"aa3_gpsx.mat: only 0 finite GPS fixes"):
        load_victoria_park(p)


def test_broken_simulated_runs_name_the_file(tmp_path: Path) -> None:
    """Reliability D25: meta.json not an object, a truncated scans.npz and inconsistent arrays."""
    from robopercept.cli.main import main
    from robopercept.io.datasets.simulated import load_simulated

    r = tmp_path / "r"
    assert (
        main(
            [
                "sim",
                "--steps",
                "10",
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
    meta = (r / "meta.json").read_text()
    (r / "meta.json").write_text("[1, 2, 3]")
    with pytest.raises(DatasetFormatError, match=r"meta.json: expected a JSON object, got list"):
        load_simulated(r)
    (r / "meta.json").write_text(meta)
    good = (r / "scans.npz").read_bytes()
    (r / "scans.npz").write_bytes(good[: len(good) // 2])
    with pytest.raises(DatasetFormatError, match=r"scans.npz: not a valid .npz"):
        load_simulated(r)
    import io

    with np.load(io.BytesIO(good)) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["range"] = arrays["range"][:, :3]
    np.savez(r / "scans.npz", **arrays)
    with pytest.raises(DatasetFormatError, match=r"scans.npz: range has shape"):
        load_simulated(r)


def test_simulated_run_trajectory_errors_name_the_right_file(tmp_path: Path) -> None:
    """Reliability D29: a duplicated TUM line said 'SlamLog.odometry: expected shape', an empty
    groundtruth.tum blamed measurements.csv; now each names the file (and line)."""
    from robopercept.cli.main import main
    from robopercept.io.datasets.simulated import slamlog_from_simulated

    r = tmp_path / "r"
    args = ["sim", "--steps", "10", "--image-every", "0", "--no-pinhole", "--quiet"]
    assert main([*args, "--out", str(r)]) == 0
    tum = (r / "groundtruth.tum").read_text().splitlines()
    (r / "groundtruth.tum").write_text("\n".join([*tum[:4], tum[3], *tum[4:]]) + "\n")
    with pytest.raises(DatasetFormatError, match=r"groundtruth.tum:5: timestamps must increase"):
        slamlog_from_simulated(r)
    (r / "groundtruth.tum").write_text("")
    with pytest.raises(DatasetFormatError, match=r"groundtruth.tum: 0 poses"):
        slamlog_from_simulated(r)
    (r / "groundtruth.tum").write_text("\n".join(tum[:-2]) + "\n")
    with pytest.raises(DatasetFormatError, match=r"odometry.csv: 9 odometry rows for the 8 poses"):
        slamlog_from_simulated(r)
    zero = [*tum[2].split()[:4], "0", "0", "0", "0"]
    (r / "groundtruth.tum").write_text("\n".join([*tum[:2], " ".join(zero), *tum[3:]]) + "\n")
    with pytest.raises(DatasetFormatError, match=r"groundtruth.tum:3: zero quaternion"):
        slamlog_from_simulated(r)
