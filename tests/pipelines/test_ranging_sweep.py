"""Range acceptance over seeds 0-9, not one seed (issue: results that hold beyond our own test
data). One sweep of the full pipeline over the seeds; each seed draws its own training poses,
training-world variants, test world (moved furniture, other lighting) and test poses. The sweep
runs in this test worker (scheduler "serial"): the Dask path gives the same numbers
(tests/eval/test_sweep.py) but here its two workers would compete with the other test worker,
and measured on 2 seeds they cost 1.9x the CPU (98 s user + 43 s sys vs 69 + 5 s serial)."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.pipelines.sweep import run_sweep

# one worker runs the whole module (make test uses --dist loadgroup): its module-scoped sweep of
# 10 seeds (~5 CPU-minutes) would otherwise be run once by each worker that gets one of its tests
pytestmark = pytest.mark.xdist_group("range_sweep")

CONFIGS = ("feature_gp", "pca_gp", "lda_gp", "feature_gp_gbp", "pca_gp_gbp", "lda_gp_gbp")


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("range_sweep") / "sweep"
    return run_sweep(
        out=out, pipeline="range", seeds="0-9", scheduler="serial", keep_runs=False
    ).result


def test_every_seed_ran(sweep):
    assert len(sweep.rows) == 10 and not sweep.failed()


def test_feature_gp_beats_the_best_single_feature_baseline_at_every_seed(sweep):
    base = np.min(
        [sweep.column(f"baseline_{b}_rmse_m") for b in ("boundary-row", "sobel-row", "canny-row")],
        axis=0,
    )
    ratio = {c: sweep.column(f"{c}_rmse_m") / base for c in CONFIGS}
    print({c: (round(float(np.median(r)), 3), round(float(r.max()), 3)) for c, r in ratio.items()})
    for c, r in ratio.items():
        assert np.all(r < 1.0), c  # every GP configuration beats every baseline, every seed
    assert np.median(ratio["feature_gp"]) <= 0.6 and ratio["feature_gp"].max() <= 0.7
    assert np.median(ratio["feature_gp_gbp"]) <= 0.6 and ratio["feature_gp_gbp"].max() <= 0.7


def test_95_percent_intervals_are_calibrated_at_every_seed(sweep):
    cov = {c: sweep.column(f"{c}_coverage95") for c in CONFIGS}
    print({c: (round(float(v.min()), 3), round(float(v.max()), 3)) for c, v in cov.items()})
    # 16 test images per seed set the spread, not the method (8 gave 0.911-0.980); the upper
    # bound was 0.98 until the renderer's texture hash changed (2026-12-24): PCA then 0.932-0.982
    for c, v in cov.items():
        assert np.all((v >= 0.90) & (v <= 0.985)), (c, v.round(3).tolist())


def test_predicted_map_walls_match_the_laser_map(sweep):
    prec = sweep.column("map_occupied_precision")
    corr = sweep.column("map_probability_correlation")
    print({"precision": prec.round(3).tolist(), "correlation": corr.round(3).tolist()})
    # precision is noisy where the blurred predicted map has few cells above 0.5 (recall
    # 0.01-0.33: walls predicted with ~0.5 m sd spread their reflections over several cells)
    assert np.median(prec) >= 0.8
    assert corr.min() >= 0.55
