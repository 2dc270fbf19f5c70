"""Force signal processing against synthetic signals with known onsets."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.errors import InvalidInputError, ShapeError
from robopercept.sensors.force import (
    AbortMonitor,
    Decision,
    ForceFilter,
    causal_filter,
    contact_onset,
    cusum_onset,
    detect_contacts,
    filter_force,
    push_features,
    time_over_threshold,
)

RATE = 100.0


def _ramp(seed: int, onset: float = 0.5, slope: float = 1.5, noise: float = 0.01):
    rng = np.random.default_rng(seed)
    t = np.arange(0, 2.0, 1 / RATE)
    truth = np.clip(slope * (t - onset), 0, None)
    return t, truth, truth + rng.normal(0, noise, t.size)


@pytest.mark.parametrize("seed", range(5))
def test_filter_reduces_noise_and_removes_spikes(seed: int) -> None:
    t, truth, f = _ramp(seed)
    f[[30, 90, 150]] += 2.0  # spikes
    y = filter_force(f, RATE, median=5, cutoff_hz=10)
    raw_rmse = np.sqrt(np.mean((f - truth) ** 2))
    rmse = np.sqrt(np.mean((y - truth) ** 2))
    assert rmse < 0.2 * raw_rmse and rmse < 0.01
    # the streaming filter follows with a delay but no spikes
    ff = ForceFilter(RATE, median=3, cutoff_hz=10)
    ys = np.array([ff(v) for v in f])
    assert np.max(np.abs(ys - truth)[t > 0.2]) < 0.12
    np.testing.assert_allclose(causal_filter(t, truth, cutoff_hz=None), truth)


@pytest.mark.parametrize("seed", range(10))
def test_contact_onset_within_two_samples(seed: int) -> None:
    onset = 0.4 + 0.1 * seed
    t, truth, f = _ramp(seed, onset=onset, slope=3.0)
    # hysteresis on the clean signal: exact to a sample
    ev = detect_contacts(t, truth, on=0.15)
    assert len(ev) == 1 and abs(ev[0].onset - (onset + 0.05)) <= 1.01 / RATE
    # on noisy data with baseline removal + causal filter: a bounded, positive delay
    tc = contact_onset(t, f + 0.7)  # an untared offset of 0.7 N
    assert tc is not None and -1e-9 <= tc - (onset + 0.05) <= 4 / RATE
    i = cusum_onset(f, baseline=20)
    assert i is not None and abs(t[i] - onset) <= 6 / RATE


def test_hysteresis_events_and_spikes() -> None:
    t = np.arange(0, 1, 0.01)
    f = np.zeros_like(t)
    f[10:30] = 1.0
    f[31] = 1.0  # a one-sample spike after release: a separate short contact
    f[50:80] = 1.0
    f[60] = 0.4  # dips above `off`: the contact continues
    ev = detect_contacts(t, f, on=0.8, off=0.3)
    assert [(round(e.onset, 2), round(e.release, 2)) for e in ev] == [
        (0.1, 0.3),
        (0.31, 0.32),
        (0.5, 0.8),
    ]
    ev = detect_contacts(t, f, on=0.8, off=0.3, min_duration=0.05)
    assert len(ev) == 2 and ev[1].duration == pytest.approx(0.3)
    assert time_over_threshold(t, f, 0.8) == pytest.approx(0.2 + 0.01 + 0.29)
    with pytest.raises(InvalidInputError):
        detect_contacts(t, f, on=0.2, off=0.5)
    with pytest.raises(InvalidInputError, match="increase"):
        detect_contacts(t[::-1], f, on=0.5)
    with pytest.raises(ShapeError):
        detect_contacts(t, f[:-1], on=0.5)


def test_abort_monitor_latency_spikes_and_hard_limit() -> None:
    t, _, f = _ramp(0, onset=0.5, slope=1.5, noise=0.005)
    mon = AbortMonitor(0.6, rate=RATE, confirm=3)
    i = mon.run(t, f)
    # crosses 0.6 N at 0.9 s; 3 readings + filter delay, then abort
    assert i is not None and 0.9 <= t[i] <= 0.9 + 0.06
    assert mon.abort_force < 0.6 * 1.2 and mon.latency <= mon.latency_budget
    assert mon.update(5.0, 0.0) is Decision.ABORT  # stays aborted
    spiky = np.zeros(100)
    spiky[[10, 40, 70]] = 1.0  # single spikes over the threshold but under the hard limit
    assert AbortMonitor(0.6, rate=RATE).run(np.arange(100) / RATE, spiky) is None
    spiky[80] = 1.3  # over 2 x threshold: immediate
    assert AbortMonitor(0.6, rate=RATE).run(np.arange(100) / RATE, spiky) == 80
    with pytest.raises(InvalidInputError):
        AbortMonitor(float("nan"))


def test_push_features() -> None:
    t = np.arange(0, 2, 0.01)
    f = np.clip(1.5 * (t - 0.5), 0, None)
    slip = t >= 0.8
    f[slip] = 0.3  # static peak 0.45 N at 0.8 s, then sliding at 0.3 N
    peak, at, slope = push_features(t, f, at_time=0.2)
    assert peak == pytest.approx(0.45, abs=0.016)
    assert at == pytest.approx(1.5 * 0.2 + 0.03, abs=0.02)
    assert slope == pytest.approx(1.5, rel=0.05)
    assert push_features(t, np.zeros_like(t)).tolist() == [0.0, 0.0, 0.0]
