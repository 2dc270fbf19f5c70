"""Noise calibration on real data: calibrate on MRCLAM Dataset1's five robots (Vicon truth),
then run every robot of Dataset6 — a different day, raw timestamps, never used to calibrate —
with the calibrated models. Consistent (mean NEES <= 10) where the default models are not, at no
cost in ATE."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.io.datasets.mrclam import load_mrclam
from robopercept.pipelines.slam import slam_metrics
from robopercept.slam import calibrate_noise, run_slam

ROBOTS = (1, 2, 3, 4, 5)


@pytest.fixture(scope="module")
def data():
    root = need_dataset("mrclam")
    d1 = [load_mrclam(root / "MRCLAM_Dataset1", r) for r in ROBOTS]
    d6 = [load_mrclam(root / "MRCLAM_Dataset6_raw", r) for r in ROBOTS]
    return d1, d6


def _run(log, method, cal=None):
    kw = {} if cal is None else {"motion": cal.motion, "sensor": cal.sensor}
    res = run_slam(log, method=method, n_particles=500, **kw)
    m = slam_metrics(log, res)
    return m["nees_mean"], m["ate_rmse_m"]


def test_ekf_localization_calibrated_on_one_dataset_is_consistent_on_another(data):
    d1, d6 = data
    cal = calibrate_noise(
        d1,
        [lg.truth for lg in d1],
        method="ekf-loc",
        motion_scales=(1.0, 4.0, 8.0),  # a coarse grid keeps the test short; a finer one
        sensor_scales=(1.0, 2.0),  # (1-8 x 1-2, 12 pairs) chose the same (motion x4, sensor x2)
    )
    print({k: cal.stats[k] for k in ("motion_scale", "sensor_scale", "nees_before", "nees_after")})
    assert max(cal.stats["nees_after"]) <= 10.0
    before = [_run(lg, "ekf-loc") for lg in d6]
    after = [_run(lg, "ekf-loc", cal) for lg in d6]
    print({"before": np.round(before, 3).tolist(), "after": np.round(after, 3).tolist()})
    assert max(n for n, _ in before) > 10.0  # the default models: overconfident
    for (_, a0), (n1, a1) in zip(before, after, strict=True):
        assert 1.0 <= n1 <= 10.0, n1
        assert a1 <= 1.05 * a0 + 0.01, (a0, a1)
    # the residual diagnostics say why white noise at the residuals' RMS cannot be consistent
    res = cal.stats["residuals"][0]
    assert res["range_lag1"] > 0.8 and res["range_rms_m"] < 0.2


def test_mcl_calibrated_on_one_dataset_is_consistent_on_both(data):
    """MCL with roughening: the default models are consistent on Dataset6 already but not on
    Dataset1's robot 5 (34); calibrated on Dataset1 it is within 10 on every robot of both."""
    d1, d6 = data
    cal = calibrate_noise(
        d1,
        [lg.truth for lg in d1],
        method="mcl",
        n_particles=500,
        motion_scales=(0.5, 1.0),  # coarse (see above); 0.5-2 x 1-2 also picks (0.5, 2)
        sensor_scales=(1.0, 2.0),
        ate_tolerance=0.10,
    )
    print({k: cal.stats[k] for k in ("motion_scale", "sensor_scale", "nees_before", "nees_after")})
    assert max(cal.stats["nees_before"]) > 10.0 and max(cal.stats["nees_after"]) <= 10.0
    after = [_run(lg, "mcl", cal) for lg in d6]
    print({"dataset6": np.round(after, 3).tolist()})
    for n1, a1 in after:
        assert 1.0 <= n1 <= 10.0 and a1 <= 0.30, (n1, a1)  # default models: ATE 0.23-0.25 m
    assert max(cal.stats["ate_after_m"]) <= 0.20  # Dataset1's MCL bound (test_mrclam.py)


def test_calibration_refuses_bad_references(data):
    from robopercept.core.errors import InvalidInputError
    from robopercept.types import Trajectory

    d1, _ = data
    lg = d1[0]
    with pytest.raises(InvalidInputError, match="one reference per log"):
        calibrate_noise(d1[:2], [lg.truth])
    short = Trajectory(lg.stamp[:10], lg.truth.poses[:10])
    with pytest.raises(InvalidInputError, match="one pose per step"):
        calibrate_noise(lg, short)
    with pytest.raises(InvalidInputError, match="window_s"):
        calibrate_noise(lg, lg.truth, window_s=0.0)
