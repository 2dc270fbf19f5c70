"""Sweeps: the same numbers serially and on a Dask LocalCluster, failed runs kept as rows, seed
lists parsed strictly, and the CLI run the way a user would."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from robopercept.cli.main import main
from robopercept.core.errors import InvalidInputError
from robopercept.eval.sweep import SweepTask, parse_seeds, sweep, sweep_tasks
from robopercept.pipelines.ranging import run_ranging
from robopercept.pipelines.sweep import run_sweep

SMALL = {"features": ("lda",), "gbp": False, "n_train": 6, "n_test": 2}


def flaky(source, *, out, seed, scale=1.0, **_):
    """A pipeline stand-in: fails on odd seeds, reports a NaN on seed 4."""
    if seed % 2:
        raise InvalidInputError(f"seed {seed} is odd")
    return {"err": scale * seed, "nan_on_4": math.nan if seed == 4 else 1.0}


def test_parse_seeds():
    assert parse_seeds("0-3,7") == [0, 1, 2, 3, 7]
    assert parse_seeds(5) == [5] and parse_seeds([2, 1]) == [2, 1]
    for bad in ("", "a-b", "3-1", "1,1", "-2", "0-9999999"):
        with pytest.raises(InvalidInputError, match="seeds"):
            parse_seeds(bad)


def test_tasks_grid_and_labels(tmp_path):
    a, b = tmp_path / "x" / "run", tmp_path / "y" / "run"
    a.mkdir(parents=True)
    b.mkdir(parents=True)
    tasks = sweep_tasks("0-1", [a, b], {"robot": [1, 2]})
    assert len(tasks) == 8
    assert len({t.label for t in tasks}) == 8  # same base name, still unique directories
    assert tasks[0] == SweepTask("run_robot=1_seed0", 0, str(a), {"robot": 1})
    with pytest.raises(InvalidInputError, match="no values"):
        sweep_tasks("0", vary={"robot": []})


def test_failed_runs_are_rows_and_statistics_skip_nan():
    t = sweep(flaky, sweep_tasks("0-5"), scale=2.0)
    assert [r["status"] for r in t.rows] == ["ok", "failed"] * 3
    assert "seed 1 is odd" in t.failed()[0]["error"]
    s = t.summary()
    assert s["err"]["mean"] == pytest.approx(4.0) and s["err"]["max"] == 8.0
    assert s["nan_on_4"]["n"] == 2 and s["nan_on_4"]["n_nonfinite"] == 1
    with pytest.raises(InvalidInputError, match=r"every run failed.*seed 1 is odd"):
        sweep(flaky, sweep_tasks("1,3"))


def test_dask_local_cluster_gives_the_serial_numbers(tmp_path):
    pytest.importorskip("distributed")
    tasks = sweep_tasks("0-1")  # one run per worker: enough to compare the schedulers
    serial = sweep(run_ranging, tasks, out=tmp_path / "serial", **SMALL)
    seen = []
    dask = sweep(
        run_ranging,
        tasks,
        out=tmp_path / "dask",
        scheduler="local",
        n_workers=2,
        progress=lambda *a: seen.append(a),
        **SMALL,
    )
    assert seen[-1] == ("runs", 2, 2) and len(seen) == 2
    assert [r["label"] for r in dask.rows] == [t.label for t in tasks]
    for rs, rd in zip(serial.rows, dask.rows, strict=True):
        assert rs["status"] == rd["status"] == "ok"
        for m in serial.metrics:
            assert rd[m] == pytest.approx(rs[m], rel=1e-9, abs=1e-12, nan_ok=True), m
    assert (tmp_path / "dask" / "seed1" / "metrics.json").is_file()
    # the spread is real: two seeds do not give one number
    assert np.ptp(serial.column("lda_gp_rmse_m")) > 0


def test_run_sweep_writes_table_summary_and_report(tmp_path):
    run = run_sweep(out=tmp_path / "sw", pipeline=flaky, seeds="0-5", vary={"scale": [1.0, 3.0]})
    assert run.metrics["runs"] == 12 and run.metrics["runs_failed"] == 6
    assert run.metrics["err_max"] == 12.0 and run.metrics["err_min"] == 0.0
    lines = (tmp_path / "sw" / "sweep.csv").read_text().splitlines()
    assert len(lines) == 13 and lines[0].startswith("label,seed,source,scale,status")
    html = run.report_path.read_text()
    assert "Failed runs" in html and "seed 3 is odd" in html
    m = json.loads((tmp_path / "sw" / "metrics.json").read_text())
    assert m["meta"]["pipeline"] == "flaky" and m["meta"]["seeds"] == [0, 1, 2, 3, 4, 5]


def test_cli_sweep_passes_pipeline_arguments(tmp_path, capsys):
    out = tmp_path / "cli"
    argv = ["sweep", "range", "--seeds", "0,1", "--scheduler", "serial", "--out", str(out)]
    argv += ["--", "--features", "lda", "--no-gbp"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "runs: 2 (0 failed)" in printed and "lda_gp_rmse_m: median" in printed
    m = json.loads((out / "metrics.json").read_text())
    assert "lda_gp_rmse_m_median" in m and "pca_gp_rmse_m_median" not in m
    assert (out / "runs" / "seed1" / "report.html").is_file()
    # a bad pipeline argument fails every run and says why, in one line
    assert (
        main(
            [
                "sweep",
                "range",
                "--seeds",
                "0",
                "--scheduler",
                "serial",
                "--out",
                str(tmp_path / "bad"),
                "--",
                "--features",
                "sift",
            ]
        )
        == 2
    )
    assert "every run failed" in capsys.readouterr().err
    assert main(["sweep", "range", "--out", str(tmp_path / "b2"), "--", "--seed", "3"]) == 2
    assert main(["sweep", "range", "--vary", "robot", "--out", str(tmp_path / "b3")]) == 2
