"""Visual localization end to end on rendered frames: colour blobs -> tracker -> visual SLAM,
scored against the simulator's truth; and the ``localize`` command on a user's recording."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from robopercept.camera import save_camera
from robopercept.cli.main import main
from robopercept.pipelines.visual_localization import SIM_CAMERA, score_visual
from robopercept.sim.flythrough import make_flythrough, scaled_camera
from robopercept.slam.visual_slam import visual_slam

pytestmark = pytest.mark.xdist_group("visual")

CAM = scaled_camera(SIM_CAMERA, 0.5)  # 320x240: the test's renders, 80 deg field of view
SIGMA = 1.5  # px at 320 (3 px at 640)


@pytest.fixture(scope="module")
def rendered() -> dict[int, tuple]:
    out = {}
    for seed in (0, 1, 2):
        fl = make_flythrough("office", seed=seed, rate=10.0, camera=CAM)
        out[seed] = fl.visual_log()
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ekf_slam_on_rendered_detections_with_true_identities(rendered, seed) -> None:
    """The estimator on real detections (box centres from rendered frames, 2 % gross outliers)
    when the association is right: measured ATE 0.31, 0.26, 0.37 of dead reckoning's, NEES
    2.4, 2.9, 2.8 (seeds 3-9: 0.44, 0.28, 0.19, 0.46, 0.24, 0.14, 0.63; NEES 4.8, 1.3, 3.8,
    1.4, 3.5, 0.9, 2.0). Before the second-order term in rho seed 1 diverged (0.89, NEES
    12.7) and seed 7 too (0.97, NEES 66)."""
    log, _ = rendered[seed]
    ok = log.true_id >= 0
    # false positives keep their tracker id, offset so that it cannot equal an object id
    true = dataclasses.replace(log, track=np.where(ok, log.true_id, 10**6 + log.track))
    m = score_visual(true, visual_slam(true, sigma_px=SIGMA))
    assert m["ate_ratio_to_dead_reckoning"] <= 0.5 and m["ate_m"] <= 0.1, m
    assert m["nees_mean"] <= 4.0, m
    assert m["landmark_median_m"] <= 0.15 and m["landmarks_matched"] >= 25, m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ekf_slam_with_the_tracker_keeps_identities(rendered, seed) -> None:
    """With the tracker's identities (what a user gets): nearly every update goes to the right
    landmark and the map holds most objects (median error measured 0.33 m at worst); the path
    is no worse than 2x dead reckoning's
    (measured 0.73, 0.62, 1.35: see the acceptance test below)."""
    log, _ = rendered[seed]
    m = score_visual(log, visual_slam(log, sigma_px=SIGMA))
    assert m["association_purity"] >= 0.98, m
    assert m["landmarks_localised"] >= 25 and m["landmark_median_m"] <= 0.4, m
    assert m["ate_ratio_to_dead_reckoning"] <= 2.0, m


@pytest.mark.xfail(
    strict=True,
    reason="issue 23 acceptance not met: the IoU tracker fragments "
    "the thin posts (3 tracks per object) and re-identification is off",
)
def test_acceptance_tracked_flythrough_within_a_quarter_of_dead_reckoning(rendered) -> None:
    for seed in (0, 1, 2):
        log, _ = rendered[seed]
        m = score_visual(log, visual_slam(log, sigma_px=SIGMA))
        assert m["ate_ratio_to_dead_reckoning"] <= 0.25 and m["ate_m"] <= 0.15


@pytest.fixture(scope="module")
def injected(rendered) -> tuple:
    """Seed 0 with 20 % missed detections and identity switches on ~10 % of the tracks."""
    log0, _ = rendered[0]
    clean = score_visual(log0, visual_slam(log0, sigma_px=SIGMA))
    fl = make_flythrough("office", seed=0, rate=10.0, camera=CAM)
    log, col = fl.visual_log(miss_rate=0.2, switch_rate=0.1)
    assert 0.7 < len(log.step) / len(log0.step) < 0.9  # the misses were injected
    res = visual_slam(log, sigma_px=SIGMA)
    return clean, log, col, res


def test_injected_misses_and_switches(injected) -> None:
    """The path stays within 1.5x of the clean run's error; swaps are split."""
    clean, log, col, res = injected
    m = score_visual(log, res)
    assert m["ate_m"] <= 1.5 * clean["ate_m"] + 0.02, (m["ate_m"], clean["ate_m"])
    splits = {t for _, kind, t, _ in res.meta["events"] if kind == "split"}
    swaps = [e for e in col.injected if e.kind == "swap"]
    assert len(col.injected) >= 3 and swaps
    assert sum(e.old in splits or e.new in splits for e in swaps) >= 2, (swaps, splits)


def test_every_injected_swap_is_split(injected) -> None:
    """Measured 3 of 3 at seed 0 (2 of 3 before the class check), 6 of 7 at seed 1 (the 7th
    swapped two tracks at the first frame of both: nothing to split), 1 of 1 at seed 2. Swaps
    across classes split at once (a track's class cannot change); same-class ones by gating."""
    _, _, col, res = injected
    splits = {t for _, kind, t, _ in res.meta["events"] if kind == "split"}
    swaps = [e for e in col.injected if e.kind == "swap"]
    assert all(e.old in splits or e.new in splits for e in swaps), (swaps, splits)


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("rec")
    fl = make_flythrough("office", seed=3, length=10.0, rate=10.0, camera=CAM)
    files = fl.write(d)
    return {"dir": d, **files}


def _folder_args(recording: dict) -> list[str]:
    """`localize` on the recording as a user's folder: images, camera.yaml, odometry.csv."""
    return [
        "localize",
        str(recording["dir"] / "images"),
        "--camera",
        str(recording["camera"]),
        "--odometry",
        str(recording["odometry"]),
    ]


def test_localize_a_users_recording(recording, tmp_path) -> None:
    """A folder of PNGs, camera.yaml, odometry.csv and a TUM reference, as a user has them."""
    d = recording["dir"]
    args = [
        *_folder_args(recording),
        "--reference",
        str(recording["groundtruth"]),
        "--out",
        str(tmp_path / "out"),
        "--quiet",
    ]
    assert main(args) == 0
    o = tmp_path / "out"
    for f in ("trajectory.tum", "landmarks.csv", "tracks.txt", "report.html", "trajectory.png"):
        assert (o / f).is_file(), f
    m = json.loads((o / "metrics.json").read_text())
    assert m["frames"] == 174 and m["sightings"] > 500
    assert m["ate_m"] <= 0.15 and "association_purity" not in m  # a TUM reference: no objects
    assert m["nees_mean"] <= 6.0
    lm = (o / "landmarks.csv").read_text().splitlines()
    assert lm[0].startswith("id,x,y,z,cov_xx") and len(lm) > 20
    assert len((o / "tracks.txt").read_text().splitlines()) == m["sightings"]
    # the input folder is untouched
    assert len(list((d / "images").iterdir())) == 174


def test_localize_names_what_is_missing_or_wrong(recording, tmp_path, capsys) -> None:
    d = recording["dir"]
    base = ["localize", str(d / "images"), "--out", str(tmp_path / "o"), "--quiet"]
    assert main([*base, "--camera", str(recording["camera"])]) == 2
    assert "needs odometry (--odometry" in capsys.readouterr().err
    cam = make_flythrough("office", seed=3, length=10.0, camera=SIM_CAMERA).camera
    big = save_camera(cam, tmp_path / "cam640.yaml")
    assert main([*base, "--camera", str(big), "--odometry", str(recording["odometry"])]) == 2
    err = capsys.readouterr().err
    assert "640x480" in err and "320x240" in err
    short = tmp_path / "odo.csv"
    short.write_text("\n".join(recording["odometry"].read_text().splitlines()[:50]) + "\n")
    assert main([*base, "--camera", str(recording["camera"]), "--odometry", str(short)]) == 2
    assert "49 odometry rows for 174 frames" in capsys.readouterr().err
    bad = tmp_path / "odo_bad.csv"
    lines = recording["odometry"].read_text().splitlines()
    lines[7] = "0.7,nan,0.1,0.0"
    bad.write_text("\n".join(lines) + "\n")
    assert main([*base, "--camera", str(recording["camera"]), "--odometry", str(bad)]) == 2
    assert "odo_bad.csv:8" in capsys.readouterr().err


def test_localize_a_bag_gives_the_folder_runs_metrics(recording, tmp_path, capsys) -> None:
    """The same recording as a ROS 2 bag (images, CameraInfo, Odometry poses): `localize BAG`
    takes the camera and the odometry from it, by stamp, and scores as the folder run does."""
    pytest.importorskip("rosbags")
    from robopercept.camera import load_camera
    from robopercept.geometry.kinematics import compose_odometry
    from robopercept.io.rosbag import BagStreams, write_bag
    from robopercept.io.video import open_source
    from robopercept.pipelines.visual_localization import read_odometry
    from robopercept.types import Trajectory

    d = recording["dir"]
    frames = list(open_source(d / "images"))
    stamps = np.arange(len(frames)) * 0.1 + 1000.0  # a bag's own clock
    odo = read_odometry(recording["odometry"], len(frames))
    poses = compose_odometry(np.array([2.0, -1.0, 0.3]), odo)  # odom frame != map frame
    bag = write_bag(
        tmp_path / "run_bag",
        BagStreams(
            images=[(t, fr.image) for t, fr in zip(stamps, frames, strict=True)],
            camera=load_camera(recording["camera"]),
            odometry=Trajectory(stamps, poses),
        ),
    )
    ref = ["--reference", str(recording["groundtruth"]), "--quiet"]
    folder = _folder_args(recording)
    assert main([*folder, *ref, "--out", str(tmp_path / "folder")]) == 0
    assert main(["localize", str(bag), *ref, "--out", str(tmp_path / "bag")]) == 0
    a = json.loads((tmp_path / "folder" / "metrics.json").read_text())
    b = json.loads((tmp_path / "bag" / "metrics.json").read_text())
    for k in ("frames", "sightings", "ate_m", "ate_dead_reckoning_m", "nees_mean", "landmarks"):
        assert b[k] == pytest.approx(a[k], rel=1e-6), k
    # a bag without the odometry topic names what it has
    noodo = write_bag(
        tmp_path / "no_odo",
        BagStreams(images=[(t, fr.image) for t, fr in zip(stamps[:5], frames, strict=False)]),
    )
    assert main(["localize", str(noodo), "--camera", str(recording["camera"]), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "no topic '/odom'" in err and "/camera/image_raw" in err
    # --topic on a folder is refused (it was ignored)
    assert main([*folder, "--topic", "/cam", "--out", str(tmp_path / "t")]) == 2
    assert "'/cam'" in capsys.readouterr().err
