import numpy as np
import pytest

from robopercept.cli.main import main
from robopercept.io.datasets.simulated import load_simulated
from robopercept.sim.run import SimConfig, simulate

FAST = SimConfig(image_every=25, pinhole=True)


def _bytes(d):
    return {
        p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()
    }


def test_same_seed_same_bytes_and_loader(tmp_path):
    a = simulate("office", tmp_path / "a", steps=50, seed=3, config=FAST)
    simulate("office", tmp_path / "b", steps=50, seed=3, config=FAST)
    simulate("office", tmp_path / "c", steps=50, seed=4, config=FAST)
    ba, bb, bc = _bytes(tmp_path / "a"), _bytes(tmp_path / "b"), _bytes(tmp_path / "c")
    assert ba == bb
    assert (
        ba["odometry.csv"] != bc["odometry.csv"]
        and ba["images/panorama_00000.png"] != bc["images/panorama_00000.png"]
    )
    expected = {
        "groundtruth.tum",
        "odometry.csv",
        "landmarks.csv",
        "measurements.csv",
        "scans.npz",
        "panoramas.npz",
        "camera.yaml",
        "meta.json",
    }
    assert expected <= set(ba)
    assert {
        "images/panorama_00025.png",
        "images/donut_00025.png",
        "images/pinhole_00025.png",
    } <= set(ba)

    run = load_simulated(tmp_path / "a")
    np.testing.assert_allclose(run.truth.poses, a.truth.poses, atol=1e-8)
    assert len(run.scans) == 50 and run.panorama_true_range.shape == (2, 360)
    assert len(run.landmarks) == 20 and run.measurements["id"].dtype == np.int64
    # odometry integrates back to the truth when the noise is removed? no: it is noisy, but close
    assert (
        np.abs(
            np.mean(run.odometry[:, 4])
            - np.mean(np.linalg.norm(np.diff(a.truth.poses[:, :2], axis=0), axis=1))
        )
        < 0.01
    )
    assert run.meta["seed"] == 3 and run.meta["laser"]["beams"] == 360


def test_facade_flyby(tmp_path):
    simulate("facade", tmp_path / "f", steps=3, seed=0)
    run = load_simulated(tmp_path / "f")
    assert run.truth.poses.shape == (3, 7) and len(run.images("pinhole")) == 3
    assert np.all(np.abs(run.ranges[:, 1] - 6.0) < 1.0)  # the facade is 6 m in front


def test_cli_sim(tmp_path, capsys):
    assert (
        main(
            [
                "sim",
                "store",
                "--steps",
                "10",
                "--image-every",
                "0",
                "--out",
                str(tmp_path / "s"),
                "--quiet",
            ]
        )
        == 0
    )
    assert (tmp_path / "s" / "scans.npz").exists()
    assert main(["sim", "nowhere", "--out", str(tmp_path / "x")]) == 2
    assert "expected one of office" in capsys.readouterr().err


def test_bad_steps(tmp_path):
    from robopercept.core.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="steps"):
        simulate("office", tmp_path / "z", steps=0)
