import importlib.util
import json

import numpy as np

from robopercept.cli.main import main


def test_range_cli_writes_outputs(tmp_path, capsys, request):
    out, rrd = tmp_path / "r", tmp_path / "range.rrd"
    argv = ["range", "--features", "pca", "--no-gbp", "--out", str(out), "--quiet"]
    viz = importlib.util.find_spec("rerun") is not None  # the [viz] extra
    assert main([*argv, *(["--rerun", str(rrd)] if viz else [])]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["pca_gp_rmse_m"] < m["baseline_boundary-row_rmse_m"]
    assert 0.9 <= m["pca_gp_coverage95"] <= 0.98 and m["map_probability_correlation"] > 0.55
    with np.load(out / "predicted_scans.npz") as z:
        assert z["range"].shape == z["true_range"].shape == (16, 360)
    assert "Reflection probability maps" in (out / "report.html").read_text()
    if viz:
        _check_range_recording(
            request.getfixturevalue("rrd_columns")(rrd), out / "predicted_scans.npz"
        )
    assert main(["range", "--features", "hog", "--out", str(tmp_path / "x")]) == 2
    assert "features" in capsys.readouterr().err


def test_bad_range_inputs_name_the_file(tmp_path, capsys) -> None:
    """Reliability D27/D29: an unreadable or odd-sized panorama names its file; an empty
    feature list is refused before any work."""
    from robopercept.cli.main import main

    run = tmp_path / "run"
    assert (
        main(
            [
                "sim",
                "--steps",
                "12",
                "--image-every",
                "4",
                "--no-pinhole",
                "--out",
                str(run),
                "--quiet",
            ]
        )
        == 0
    )
    panos = sorted((run / "images").glob("panorama_*.png"))
    assert len(panos) >= 3
    assert (
        main(["range", str(run), "--features", ",", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    )
    assert "features: expected one or more" in capsys.readouterr().err
    panos[1].write_bytes(b"")
    assert (
        main(["range", str(run), "--train", str(run), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    )
    err = capsys.readouterr().err
    assert panos[1].name in err and "empty file" in err


def _check_range_recording(cols, npz) -> None:
    """One row per test scan on the `scan` timeline; the estimate's points are the pose plus
    the predicted range along each bearing, the band is range -/+ 2 sd."""
    with np.load(npz) as z:
        b, poses, r, var = z["bearing"], z["poses"], z["range"], z["range_var"]
    est, hi = cols["/world/range/estimate"], cols["/world/range/band_hi"]
    assert est["scan"] == list(range(len(poses)))
    k = 5
    pts = np.array(est["LineStrips3D:strips"][k][0])
    a = poses[k, 2] + b
    want = np.column_stack([poses[k, 0] + r[k] * np.cos(a), poses[k, 1] + r[k] * np.sin(a)])
    np.testing.assert_allclose(pts[:, :2], want, atol=1e-4)
    top = np.array(hi["LineStrips3D:strips"][k][0])[:, :2] - poses[k, :2]
    np.testing.assert_allclose(np.hypot(*top.T), r[k] + 2 * np.sqrt(var[k]), rtol=1e-5)
    assert len(cols["/world/range/truth"]["scan"]) == len(poses)
