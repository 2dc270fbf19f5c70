"""The simulated Jenga push model: load balance, the seed's experiment layout, sensor frames."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.sensors.fma import FmaTransfer, decode_frames
from robopercept.sim.jenga_push import BLOCK_MASS, floor_loads, simulate_jenga_pushes

X = np.array([-0.025, 0.0, 0.025])


@pytest.mark.parametrize("seed", range(20))
def test_floor_loads_balance_force_and_moment(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h = 0.015 + rng.uniform(-1e-3, 1e-3, 3)
    w, e = rng.uniform(0.5, 8.0), rng.normal(0, 0.003)
    n = floor_loads(h, w, e)
    assert np.all(n >= 0)
    assert n.sum() == pytest.approx(w, rel=1e-9)
    assert (n * X).sum() == pytest.approx(w * e, abs=1e-9)
    # a block below the plane through the loaded ones carries nothing (it is free)
    if (n > 0).sum() == 2:
        i, j = np.flatnonzero(n > 0)
        k = 3 - i - j
        plane = h[i] + (h[j] - h[i]) * (X[k] - X[i]) / (X[j] - X[i])
        assert h[k] <= plane + 1e-9


def test_centre_block_higher_takes_the_load() -> None:
    n = floor_loads(np.array([0.015, 0.0155, 0.015]), 3.0, 0.0)
    assert n[1] == pytest.approx(3.0) and n[0] == n[2] == 0


def test_the_seeds_experiment() -> None:
    pushes = simulate_jenga_pushes(seed=0)
    assert len(pushes) == 63  # 3 blocks x floors 4-10 x 3 rebuilds
    assert {p.floor for p in pushes} == set(range(4, 11))
    stuck = np.array([p.stuck for p in pushes])
    fs = np.array([p.static_force for p in pushes])
    assert 0 < stuck.sum() < 63
    assert fs[~stuck].max() < 0.5  # free blocks well below 1 N
    assert fs[stuck].max() > 1.0  # constrained ones up to 1 N and beyond
    assert np.all(fs[~stuck] >= 0.3 * BLOCK_MASS * 9.81 - 1e-12)  # at least their own weight
    p = pushes[0]
    r = decode_frames(p.frames)
    assert r.temperature is not None and abs(r.temperature.mean() - 24) < 1
    tf = FmaTransfer().tared(r.count[:10])
    # through the sensor and the tare: the true force to within noise + one count
    err = tf.newtons(r.count)[~r.stale] - p.force[~r.stale]
    assert np.sqrt(np.mean(err**2)) < 0.008
    # the datasheet zero (20 %) is wrong for this sensor (15 %): -0.4 N without tare
    assert FmaTransfer().newtons(r.count[:10]).mean() < -0.25
    if p.slip_stamp is not None:
        assert p.force[p.stamps < p.slip_stamp].max() <= p.static_force + 1e-12
