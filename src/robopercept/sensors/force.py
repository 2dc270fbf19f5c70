"""Force signals: denoising, contact onset (hysteresis, CUSUM), time over threshold, abort monitor.

All functions take ``stamps`` in s and ``force`` in N as (N,) arrays; the streaming pieces
(:class:`ForceFilter`, :class:`AbortMonitor`) are causal and see one reading at a time, so
what they decide is what a robot would have decided live.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from scipy import signal

from robopercept.core.errors import InvalidInputError, ShapeError

__all__ = [
    "PUSH_FEATURES",
    "SLIP_FEATURES",
    "AbortMonitor",
    "Baseline",
    "ContactEvent",
    "Decision",
    "ForceFilter",
    "baseline",
    "causal_filter",
    "contact_onset",
    "cusum_onset",
    "detect_contacts",
    "filter_force",
    "push_features",
    "slip_features",
    "time_over_threshold",
]


def _series(stamps: object, force: object) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(stamps, dtype=float)
    f = np.asarray(force, dtype=float)
    if t.ndim != 1 or f.shape != t.shape:
        raise ShapeError(
            f"stamps and force must be (N,) of one length, got {t.shape} and {f.shape}"
        )
    if t.size and not np.all(np.isfinite(t)):
        raise InvalidInputError("stamps contain NaN/Inf")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0)) + 1
        raise InvalidInputError(
            f"stamps must increase strictly; stamp {i} is {t[i]!r} after {t[i - 1]!r}"
        )
    return t, f


def filter_force(
    force: np.ndarray, rate: float, *, median: int = 5, cutoff_hz: float | None = 20.0
) -> np.ndarray:
    """Offline denoising: a running median (spikes) then a zero-phase Butterworth low-pass.

    Parameters
    ----------
    force : (N,) array
        N, sampled at ``rate`` Hz; NaN samples are filled from their neighbours.
    median : int
        Odd median window in samples (1 = none).
    cutoff_hz : float or None
        2nd-order low-pass cut-off (None = none; must be below ``rate / 2``).
    """
    f = np.asarray(force, dtype=float)
    if f.ndim != 1:
        raise ShapeError(f"force must be (N,), got {f.shape}")
    if median < 1 or median % 2 == 0:
        raise InvalidInputError(f"median must be an odd window >= 1, got {median!r}")
    bad = ~np.isfinite(f)
    if bad.all():
        return f.copy()
    if bad.any():
        idx = np.arange(f.size)
        f = f.copy()
        f[bad] = np.interp(idx[bad], idx[~bad], f[~bad])
    if median > 1 and f.size >= median:
        f = signal.medfilt(f, median)
    if cutoff_hz is not None:
        if not 0 < cutoff_hz < rate / 2:
            raise InvalidInputError(
                f"cutoff_hz must be in (0, rate/2 = {rate / 2}), got {cutoff_hz!r}"
            )
        sos = signal.butter(2, cutoff_hz, fs=rate, output="sos")
        if f.size > 15:
            f = signal.sosfiltfilt(sos, f)
    return f


class ForceFilter:
    """Causal streaming version of :func:`filter_force`.

    A median window, then a 2nd-order Butterworth low-pass; it has the group delay a live
    system has.
    """

    def __init__(self, rate: float, *, median: int = 3, cutoff_hz: float | None = 20.0) -> None:
        if median < 1 or median % 2 == 0:
            raise InvalidInputError(f"median must be an odd window >= 1, got {median!r}")
        if cutoff_hz is not None and not 0 < cutoff_hz < rate / 2:
            raise InvalidInputError(
                f"cutoff_hz must be in (0, rate/2 = {rate / 2}), got {cutoff_hz!r}"
            )
        self.rate, self.median, self.cutoff_hz = rate, median, cutoff_hz
        self._win: deque[float] = deque(maxlen=median)
        self._sos = (
            None if cutoff_hz is None else signal.butter(2, cutoff_hz, fs=rate, output="sos")
        )
        self._zi: np.ndarray | None = None

    def __call__(self, value: float) -> float:
        """Filtered value after one new reading (NaN readings repeat the last input)."""
        if not np.isfinite(value):
            if not self._win:
                return float("nan")
            value = self._win[-1]
        self._win.append(float(value))
        m = float(np.median(self._win))
        if self._sos is None:
            return m
        if self._zi is None:
            self._zi = signal.sosfilt_zi(self._sos) * m
        y, self._zi = signal.sosfilt(self._sos, [m], zi=self._zi)
        return float(y[0])


@dataclass(frozen=True)
class ContactEvent:
    """One contact: onset and release stamps (s; release None if still in contact), peak N."""

    onset: float
    release: float | None
    peak: float

    @property
    def duration(self) -> float | None:
        """Seconds in contact (None while in contact at the end of the record)."""
        return None if self.release is None else self.release - self.onset


def detect_contacts(
    stamps: np.ndarray,
    force: np.ndarray,
    *,
    on: float,
    off: float | None = None,
    min_duration: float = 0.0,
) -> list[ContactEvent]:
    """Contacts by hysteresis: starts when ``force >= on``, ends when ``force < off``.

    Parameters
    ----------
    on, off : float
        N; ``off`` defaults to ``on / 2`` and must not exceed ``on``.
    min_duration : float
        s; shorter contacts (spikes) are dropped.
    """
    t, f = _series(stamps, force)
    off = on / 2 if off is None else off
    if not (np.isfinite(on) and np.isfinite(off)) or off > on:
        raise InvalidInputError(f"need finite off <= on, got on={on!r}, off={off!r}")
    f = np.where(np.isfinite(f), f, -np.inf)
    above, below = f >= on, f < off
    events: list[ContactEvent] = []
    i, n = 0, t.size
    while i < n:
        rel = np.flatnonzero(above[i:])
        if rel.size == 0:
            break
        s = i + int(rel[0])
        rel = np.flatnonzero(below[s:])
        e = s + int(rel[0]) if rel.size else None
        seg = f[s : (e if e is not None else n)]
        rel_t = None if e is None else float(t[e])
        if e is None or rel_t - t[s] >= min_duration:
            events.append(ContactEvent(float(t[s]), rel_t, float(seg.max())))
        if e is None:
            break
        i = e
    return events


def cusum_onset(
    force: np.ndarray,
    *,
    baseline: int = 20,
    drift: float = 1.0,
    threshold: float = 8.0,
    sigma_floor: float = 1e-3,
) -> int | None:
    """First sample of an upward mean shift by one-sided CUSUM (Page 1954).

    The first ``baseline`` samples set the mean and standard deviation (floored at
    ``sigma_floor`` N); ``drift`` and ``threshold`` are in those standard deviations.
    Returns the index where the cumulative sum last left zero before crossing the
    threshold (the change point), or None.
    """
    f = np.asarray(force, dtype=float)
    if f.ndim != 1 or f.size <= baseline or baseline < 2:
        raise InvalidInputError(f"cusum_onset needs more than baseline={baseline} samples (>= 2)")
    b = f[:baseline]
    mu, sd = float(np.nanmean(b)), max(float(np.nanstd(b)), sigma_floor)
    z = np.nan_to_num((f - mu) / sd - drift, nan=0.0)
    g, start = 0.0, baseline
    for i in range(baseline, f.size):  # a recursion with a reset: inherently sequential
        g = max(0.0, g + z[i])
        if g == 0.0:
            start = i + 1
        elif g > threshold:
            return min(start, i)
    return None


def time_over_threshold(stamps: np.ndarray, force: np.ndarray, threshold: float) -> float:
    """Total s the force spends at or above ``threshold`` (sample-and-hold integration)."""
    t, f = _series(stamps, force)
    if t.size < 2:
        return 0.0
    over = np.nan_to_num(f[:-1], nan=-np.inf) >= threshold
    return float(np.sum(np.diff(t)[over]))


class Decision(StrEnum):
    """What the abort monitor tells the arm."""

    CONTINUE = "continue"
    ABORT = "abort"


@dataclass
class AbortMonitor:
    """Turns a force stream into ``continue | abort`` decisions.

    Aborts once the filtered force has stayed at or above ``threshold`` for ``confirm``
    consecutive readings (or a reading is over ``hard_limit``). After an abort it keeps
    answering ``abort``.

    Parameters
    ----------
    threshold : float
        N; typically :attr:`robopercept.learn.PushThreshold.threshold_`.
    rate : float
        Hz of the stream (for the filter).
    confirm : int
        Consecutive readings over threshold needed (rejects single spikes).
    hard_limit : float, optional
        N; an unfiltered reading at or above it aborts at once (default 2 x threshold).
    latency_budget : float
        s allowed from the first reading over threshold to the abort decision;
        :attr:`over_budget` counts aborts that took longer.
    """

    threshold: float
    rate: float = 100.0
    confirm: int = 3
    hard_limit: float | None = None
    latency_budget: float = 0.05
    cutoff_hz: float | None = 20.0
    decision: Decision = field(default=Decision.CONTINUE, init=False)
    abort_stamp: float | None = field(default=None, init=False)
    abort_force: float | None = field(default=None, init=False)
    latency: float | None = field(default=None, init=False)
    over_budget: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.threshold) and self.threshold > 0):
            raise InvalidInputError(f"threshold must be > 0 N, got {self.threshold!r}")
        if self.confirm < 1:
            raise InvalidInputError(f"confirm must be >= 1, got {self.confirm!r}")
        if self.hard_limit is None:
            self.hard_limit = 2.0 * self.threshold
        self._filter = ForceFilter(self.rate, median=1, cutoff_hz=self.cutoff_hz)
        self._run = 0
        self._first_raw: float | None = None

    def reset(self) -> None:
        """Start a new push."""
        self.__post_init__()
        self.decision, self.abort_stamp, self.abort_force, self.latency = (
            Decision.CONTINUE,
            None,
            None,
            None,
        )

    def update(self, stamp: float, force: float) -> Decision:
        """Feed one reading (s, N); returns the decision after it."""
        if self.decision is Decision.ABORT:
            return self.decision
        y = self._filter(force)
        if self._first_raw is None and np.isfinite(force) and force >= self.threshold:
            self._first_raw = stamp
        self._run = self._run + 1 if y >= self.threshold else 0
        hard = bool(np.isfinite(force) and force >= self.hard_limit)
        if self._run >= self.confirm or hard:
            self.decision = Decision.ABORT
            self.abort_stamp, self.abort_force = stamp, float(force)
            self.latency = stamp - (self._first_raw if self._first_raw is not None else stamp)
            if self.latency > self.latency_budget:
                self.over_budget += 1
        return self.decision

    def run(self, stamps: np.ndarray, force: np.ndarray) -> int | None:
        """Feed a whole record; index of the abort reading or None."""
        t, f = _series(stamps, force)
        for i in range(t.size):  # causal by construction: the monitor sees one reading at a time
            if self.update(float(t[i]), float(f[i])) is Decision.ABORT:
                return i
        return None


#: names of the columns :func:`push_features` returns
PUSH_FEATURES = ("peak", "force_at", "slope")


def push_features(
    stamps: np.ndarray,
    force: np.ndarray,
    *,
    contact_on: float = 0.03,
    at_time: float = 0.2,
    slope_window: float = 0.1,
    slip_drop: float = 0.15,
) -> np.ndarray:
    """Features of one push record (N, s) for free/stuck classification.

    Returns ``[peak, force_at, slope]``: the peak force before the first slip (the first fall
    of more than ``slip_drop`` of the running maximum; the record's maximum if it never
    slips), the force ``at_time`` s after contact onset (``force_at``: a fixed finger
    displacement at a known push speed) and the initial slope in N/s over ``slope_window`` s.
    A record with no contact (force never reaches ``contact_on``) gives zeros.
    """
    t, f = _series(stamps, force)
    f = np.nan_to_num(f, nan=0.0)
    above = np.flatnonzero(f >= contact_on)
    if above.size == 0:
        return np.zeros(3)
    i0 = int(above[0])
    seg_t, seg = t[i0:], f[i0:]
    run = np.maximum.accumulate(seg)
    drop = np.flatnonzero((seg < (1 - slip_drop) * run) & (run - seg > 2 * contact_on / 3))
    peak = float(run[drop[0]] if drop.size else run[-1])
    force_at = float(np.interp(t[i0] + at_time, seg_t, seg))
    w = seg_t <= seg_t[0] + slope_window
    slope = float(np.polyfit(seg_t[w] - seg_t[0], seg[w], 1)[0]) if w.sum() >= 2 else 0.0
    return np.array([peak, force_at, slope])


@dataclass(frozen=True)
class Baseline:
    """No-contact level of a force record: ``offset`` (N, median) and ``sigma`` (N, robust)."""

    offset: float
    sigma: float


def baseline(stamps: np.ndarray, force: np.ndarray, window: float = 0.08) -> Baseline:
    """Median and robust spread (1.4826 MAD) of the first ``window`` s (at least 5 samples)."""
    t, f = _series(stamps, force)
    if t.size < 5:
        raise InvalidInputError(f"a force record needs >= 5 samples, got {t.size}")
    b = f[: max(5, int(np.searchsorted(t, t[0] + window)))]
    b = b[np.isfinite(b)]
    if b.size == 0:
        raise InvalidInputError("the baseline window holds no finite force")
    med = float(np.median(b))
    return Baseline(med, 1.4826 * float(np.median(np.abs(b - med))))


def contact_onset(
    stamps: np.ndarray,
    force: np.ndarray,
    *,
    window: float = 0.08,
    min_on: float = 0.15,
    k_sigma: float = 6.0,
    cutoff_hz: float | None = 30.0,
) -> float | None:
    """Stamp (s) of the first contact, or None.

    Contact starts when the causally filtered, baseline-removed force reaches
    ``max(min_on, k_sigma * sigma)`` N (hysteresis release at half of it).
    """
    t, f = _series(stamps, force)
    b = baseline(t, f, window)
    y = causal_filter(t, f - b.offset, cutoff_hz=cutoff_hz)
    on = max(min_on, k_sigma * b.sigma)
    ev = detect_contacts(t, y, on=on)
    return ev[0].onset if ev else None


def causal_filter(
    stamps: np.ndarray, force: np.ndarray, *, cutoff_hz: float | None = 30.0
) -> np.ndarray:
    """2nd-order Butterworth low-pass run forwards only (what a live system sees).

    Started at the first sample's value; the rate is the median sample spacing; NaN samples
    hold the previous value.
    """
    t, f = _series(stamps, force)
    f = f.copy()
    bad = ~np.isfinite(f)
    if bad.all():
        return f
    if bad.any():
        idx = np.arange(f.size)
        good = np.flatnonzero(~bad)
        f[bad] = f[good[np.clip(np.searchsorted(good, idx[bad]) - 1, 0, None)]]
    if cutoff_hz is None or t.size < 2:
        return f
    rate = 1.0 / float(np.median(np.diff(t)))
    if not 0 < cutoff_hz < rate / 2:
        return f
    sos = signal.butter(2, cutoff_hz, fs=rate, output="sos")
    return signal.sosfilt(sos, f, zi=signal.sosfilt_zi(sos) * f[0])[0]


#: names of the columns :func:`slip_features` returns
SLIP_FEATURES = ("force", "rate", "since_contact", "of_peak", "peak_rate", "of_peak_rate")


def slip_features(
    stamps: np.ndarray,
    force: np.ndarray,
    contact: float,
    *,
    offset: float = 0.0,
    cutoff_hz: float | None = 30.0,
) -> np.ndarray:
    """(N, 6) causal per-sample features for "is the pushed object sliding yet?".

    Columns (:data:`SLIP_FEATURES`): filtered force above ``offset`` (N), its rate (N/s,
    backward difference), s since ``contact``, force over its running maximum since contact,
    the running maximum of the rate since contact, and the rate over that maximum. Before
    contact the running quantities are those of the first sample after it.
    """
    t, f = _series(stamps, force)
    y = causal_filter(t, f - offset, cutoff_hz=cutoff_hz)
    rate = np.zeros_like(y)
    if y.size > 1:
        rate[1:] = np.diff(y) / np.diff(t)
    after = t >= contact
    run = np.maximum.accumulate(np.where(after, y, -np.inf))
    run = np.where(np.isfinite(run), run, 0.0)
    rmax = np.maximum.accumulate(np.where(after, rate, 0.0))
    return np.column_stack(
        [
            y,
            rate,
            t - contact,
            y / np.maximum(run, 1e-3),
            rmax,
            rate / np.maximum(rmax, 1e-3),
        ]
    )
