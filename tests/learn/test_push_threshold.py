"""Free vs stuck on held-out simulated pushes, across seeds; the abort monitor's guarantees."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone

from robopercept.errors import InvalidInputError
from robopercept.learn import PushThreshold
from robopercept.learn.push_threshold import balanced_accuracy, best_threshold
from robopercept.sensors.fma import FmaTransfer, decode_frames
from robopercept.sensors.force import AbortMonitor
from robopercept.sim.jenga_push import simulate_jenga_pushes


def _readings(pushes):
    out = []
    for p in pushes:
        c = decode_frames(p.frames).count
        out.append((p.stamps, FmaTransfer().tared(c[:10]).newtons(c)))
    return out


def _sets(seed: int, n: int):
    return [p for k in range(n) for p in simulate_jenga_pushes(seed=seed * 100 + k)]


@pytest.fixture(scope="module")
def results():
    out = []
    for seed in range(3):
        train, test = _sets(seed, 3), _sets(1000 + seed, 3)
        xtr, xte = _readings(train), _readings(test)
        ytr = np.array([p.stuck for p in train])
        yte = np.array([p.stuck for p in test])
        model = PushThreshold().fit(xtr, ytr)
        aborts, peak_ratio = [], []
        for (t, f), p in zip(xte, test, strict=True):
            i = AbortMonitor(model.threshold_, rate=100.0, confirm=3).run(t, f)
            aborts.append(i is not None)
            peak_ratio.append(np.nan if i is None else p.force[: i + 1].max() / model.threshold_)
        out.append((model, test, xte, yte, np.array(aborts), np.array(peak_ratio)))
    return out


def test_balanced_accuracy_on_held_out_pushes(results) -> None:
    for model, _, xte, yte, _, _ in results:
        assert balanced_accuracy(yte, model.predict(xte)) >= 0.95
        assert balanced_accuracy(yte, model.predict_threshold(xte)) >= 0.95
        assert model.roc(xte, yte)["auc"] >= 0.98
        assert 0.1 < model.threshold_ < 1.0  # N: between the free and the stuck blocks


def test_abort_monitor_stops_stuck_and_spares_free(results) -> None:
    free_aborted, free_n, stuck_missed, stuck_n = 0, 0, 0, 0
    for model, test, _, yte, aborts, ratio in results:
        free_aborted += int(aborts[~yte].sum())
        free_n += int((~yte).sum())
        # every stuck push whose static friction exceeds the threshold by more than the force
        # gained while the abort is confirmed (3 readings + filter delay at 1.5 N/s: ~0.06 N,
        # i.e. 25 % of a 0.25 N threshold) is stopped before 1.5 x the threshold
        fs = np.array([p.static_force for p in test])
        must = yte & (fs >= 1.25 * model.threshold_)
        assert aborts[must].all()
        assert np.nanmax(ratio[must]) < 1.5
        stuck_missed += int((~aborts[yte]).sum())
        stuck_n += int(yte.sum())
    assert free_aborted / free_n < 0.02
    # stuck pushes whose static friction is within that margin of the threshold may slip
    # before the abort (the force-only limit; measured 4 of 339 over these seeds)
    assert stuck_missed / stuck_n < 0.03


def test_sklearn_contract_and_validation() -> None:
    m = PushThreshold(C=0.5)
    assert clone(m).get_params()["C"] == 0.5
    with pytest.raises(InvalidInputError, match="both"):
        m.fit(np.ones((4, 3)), [1, 1, 1, 1])
    with pytest.raises(InvalidInputError, match="labels"):
        m.fit(np.ones((4, 3)), [1, 0])
    assert best_threshold(np.array([0.1, 0.2, 0.5, 0.6]), np.array([0, 0, 1, 1])) == (0.35, 1.0)
