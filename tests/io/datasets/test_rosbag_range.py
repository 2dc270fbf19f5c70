"""Range-from-image data in ROS bags: panoramas with the laser's ranges at their columns."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robopercept.cli.main import main
from robopercept.core.errors import InvalidInputError
from robopercept.io.datasets.simulated import load_simulated
from robopercept.io.video import read_image
from robopercept.pipelines.ranging import load_range_dataset

pytest.importorskip("rosbags")
from robopercept.io.datasets.rosbag_range import column_bearings, range_data_from_bag
from robopercept.io.rosbag import BagScans, BagStreams, write_bag


def _sim(path: Path, seed: int) -> Path:
    argv = ["sim", "--steps", "40", "--image-every", "4", "--no-pinhole", "--seed", str(seed)]
    assert main([*argv, "--out", str(path), "--quiet"]) == 0
    return path


def _run_to_bag(
    run: Path,
    path: Path,
    fov: float = 2 * np.pi,
    drop_scan: int | None = None,
    donut: bool = False,
):
    """A sim run as a robot would record it: panoramas (or the raw donut images), a laser whose
    beams look along the panorama columns (within ``fov`` centred ahead), odometry = the true
    poses."""
    r = load_simulated(run)
    panos = [read_image(p)[0] for p in r.images("panorama")]
    frames = [read_image(p)[0] for p in r.images("donut")] if donut else panos
    bearing = column_bearings(panos[0].shape[1])
    keep = np.abs(bearing) <= fov / 2
    order = np.argsort(bearing[keep])  # a LaserScan's angles increase
    ranges = r.panorama_true_range[:, keep][:, order]
    stamps = r.panorama_stamps + 0.004  # the laser fires 4 ms after the camera
    rows = np.arange(len(stamps)) != drop_scan
    scans = BagScans(stamps[rows], ranges[rows], bearing[keep][order], 100.0)
    streams = BagStreams(
        images=list(zip(r.panorama_stamps.tolist(), frames, strict=True)),
        odometry=r.truth,
        scans=scans,
        image_topic="/omni/panorama",
    )
    return write_bag(path, streams)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("range_bags")
    train, test = _sim(d / "train", 0), _sim(d / "test", 1)
    return train, test, _run_to_bag(train, d / "train_bag"), _run_to_bag(test, d / "test_bag")


def test_bag_holds_the_runs_panoramas_ranges_and_poses(runs) -> None:
    _, test, _, bag = runs
    ref = load_range_dataset(test)
    got = load_range_dataset(bag)
    assert len(got.panoramas) == len(ref.panoramas) >= 10
    for a, b in zip(got.panoramas, ref.panoramas, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(got.bearing, ref.bearing)
    # LaserScan ranges are float32
    np.testing.assert_allclose(got.ranges, ref.ranges, rtol=1e-6, atol=0)
    np.testing.assert_allclose(got.poses, ref.poses, rtol=0, atol=1e-6)


def test_field_of_view_missing_scans_and_bad_topics(runs, tmp_path) -> None:
    _, test, _, _ = runs
    ref = load_range_dataset(test)
    bag = _run_to_bag(test, tmp_path / "front", fov=np.pi, drop_scan=2)
    d = range_data_from_bag(bag)
    ahead = np.abs(d.bearing) <= np.pi / 2
    # columns the laser does not see are unknown, the others its ranges; a panorama without a
    # scan within 50 ms is skipped and named (its neighbours' scans are 0.4 s away)
    assert np.isnan(d.ranges[:, ~ahead]).all()
    kept = np.arange(len(ref.panoramas)) != 2
    np.testing.assert_allclose(d.ranges[:, ahead], ref.ranges[kept][:, ahead], rtol=1e-6)
    assert len(d.skipped) == 1 and "no scan within 0.05 s" in d.skipped[0][1]
    assert d.skipped[0][0].startswith("/omni/panorama@")
    with pytest.raises(InvalidInputError, match=r"no topic '/laser'.*/scan"):
        range_data_from_bag(bag, scan_topic="/laser")
    with pytest.raises(InvalidInputError, match="not a ROS bag"):
        load_range_dataset(test, image_topic="/omni/panorama")


def test_range_on_bags_equals_range_on_the_runs(runs, tmp_path) -> None:
    train, test, train_bag, test_bag = runs
    common = ["--features", "pca", "--no-gbp", "--quiet"]
    assert (
        main(["range", str(test), "--train", str(train), *common, "--out", str(tmp_path / "a")])
        == 0
    )
    argv = ["range", str(test_bag), "--train", str(train_bag), "--topic", "/omni/panorama"]
    assert main([*argv, *common, "--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())
    keys = [k for k in a if k != "meta" and isinstance(a[k], float)]
    assert "pca_gp_rmse_m" in keys and "map_probability_correlation" in keys
    # the same data but the laser's float32 ranges: the baselines agree to 1e-8, the GP's
    # hyperparameters stop at a slightly other point (measured: GP metrics within 0.05 %)
    for k in keys:
        tol = 5e-3 if k.startswith(("pca_gp", "map_probability")) else 1e-6
        assert b[k] == pytest.approx(a[k], rel=tol, abs=1e-9), k


def test_raw_donut_images_are_unwarped(runs, tmp_path) -> None:
    train, test, _, _ = runs
    ref = load_range_dataset(test)
    bag = _run_to_bag(test, tmp_path / "donut", donut=True)
    got = load_range_dataset(bag, omni=True)
    np.testing.assert_allclose(got.ranges, ref.ranges, rtol=1e-6)
    # the donut's inner rings hold fewer pixels than the panorama's columns: measured 9.8-12.0
    # grey levels mean difference (9.3-11.3 with the mirror's exact ring instead of the found one)
    for a, b in zip(got.panoramas, ref.panoramas, strict=True):
        assert a.shape == b.shape and np.abs(a.astype(int) - b.astype(int)).mean() < 14
    # range on the raw images: the GP trained and tested on unwarped donuts
    tb = _run_to_bag(train, tmp_path / "donut_train", donut=True)
    common = ["--features", "pca", "--no-gbp", "--quiet"]
    args = ["range", str(test), "--train", str(train), *common, "--out", str(tmp_path / "a")]
    assert main(args) == 0
    args = ["range", str(bag), "--train", str(tb), "--omni", *common, "--out", str(tmp_path / "b")]
    assert main(args) == 0
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())
    # measured: RMSE 0.268 vs 0.241 m on the panoramas (1.11x), 95 % coverage 0.928 vs 0.921
    assert b["pca_gp_rmse_m"] < 1.3 * a["pca_gp_rmse_m"]
    assert abs(b["pca_gp_coverage95"] - a["pca_gp_coverage95"]) < 0.05
