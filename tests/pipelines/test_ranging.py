import json

import numpy as np

from robopercept.cli.main import main


def test_range_cli_writes_outputs(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["range", "--features", "pca", "--no-gbp", "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["pca_gp_rmse_m"] < m["baseline_boundary-row_rmse_m"]
    assert 0.8 <= m["pca_gp_coverage95"] <= 0.99 and m["map_agreement"] > 0.85
    with np.load(out / "predicted_scans.npz") as z:
        assert z["range"].shape == z["true_range"].shape == (8, 360)
    assert "Reflection probability maps" in (out / "report.html").read_text()
    assert main(["range", "--features", "hog", "--out", str(tmp_path / "x")]) == 2
    assert "features" in capsys.readouterr().err
