"""Grid RBPF SLAM (GMapping-style) from the raw benchmark logs, scored with the relations.

The whole logs take minutes (figures in docs/accuracy.md, from ``benchmarks/bench_laser.py
--full``); these tests run the first part of each log, at two seeds.
"""

from __future__ import annotations

import pytest
from tests.conftest import need_dataset

from robopercept.errors import InvalidInputError
from robopercept.eval.relations import relation_errors
from robopercept.io.carmen import read_carmen
from robopercept.io.relations import read_relations
from robopercept.slam.rbpf import rbpf_slam


def _score(name: str, n: int, seed: int) -> dict[str, float]:
    d = need_dataset("laser_logs")
    raw = read_carmen(d / f"{name}-raw.log.gz").subset(slice(0, n))
    res = rbpf_slam(raw, seed=seed)
    assert res.poses.shape == (n, 3) and res.meta["resamples"] >= 1
    return relation_errors(res.stamps, res.poses, read_relations(d / f"{name}.relations")).summary()


@pytest.mark.realdata
@pytest.mark.parametrize(
    ("name", "n", "seed", "bound"),
    [
        ("intel", 1000, 0, 0.03),
        ("intel", 1000, 1, 0.03),
        ("freiburg-079", 800, 0, 0.04),
        ("freiburg-079", 800, 1, 0.04),
    ],
)
def test_rbpf_on_the_raw_logs(name, n, seed, bound) -> None:
    s = _score(name, n, seed)
    # measured (seeds 0, 1): Intel 0.0213 / 0.0219 m on the 93 relations inside the first 1000
    # scans, fr079 0.0250 / 0.0253 m on 169 inside 800; whole logs in docs/accuracy.md
    assert s["relations_scored"] >= 90
    assert s["trans_mean_m"] <= bound and s["rot_mean_deg"] <= 1.0


def test_bad_arguments() -> None:
    import numpy as np

    from robopercept.io.carmen import LaserLog

    log = LaserLog(
        None,
        np.zeros(1),
        np.zeros(3),
        np.ones((1, 3), np.float32),
        np.zeros((1, 3)),
        np.zeros((1, 3)),
        np.zeros((0, 4)),
        10.0,
    )
    with pytest.raises(InvalidInputError):
        rbpf_slam(log)
    with pytest.raises(InvalidInputError):
        rbpf_slam(log, n_particles=0)
