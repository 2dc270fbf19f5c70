import json

import numpy as np

from robopercept.cli.main import main


def test_range_cli_writes_outputs(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["range", "--features", "pca", "--no-gbp", "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["pca_gp_rmse_m"] < m["baseline_boundary-row_rmse_m"]
    assert 0.9 <= m["pca_gp_coverage95"] <= 0.98 and m["map_probability_correlation"] > 0.55
    with np.load(out / "predicted_scans.npz") as z:
        assert z["range"].shape == z["true_range"].shape == (16, 360)
    assert "Reflection probability maps" in (out / "report.html").read_text()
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
