"""Helpers shared by the estimators: measurement screening, circular means, progress."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import numpy as np

from robopercept.io.datasets.slamlog import SlamLog

Progress = Callable[[int, int], None] | None

GAP_S = 5.0  # a step longer than this is counted as a large time gap


def screen(log: SlamLog, counters: Counter[str]) -> np.ndarray:
    """Mask of usable sightings; NaN/Inf and non-positive ranges are counted and dropped."""
    z = log.meas_z
    ok = np.isfinite(z).all(axis=1) & (z[:, 0] > 0)
    counters["nonfinite_measurements"] += int((~ok).sum())
    return ok


def count_gaps(log: SlamLog, counters: Counter[str]) -> None:
    counters["large_time_gaps"] += int(np.sum(np.diff(log.stamp) > GAP_S))


def circular_mean_pose(states: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean pose ``(3,)`` (circular heading) and covariance ``(3, 3)`` of ``(M, 3)``."""
    mx = w @ states[:, :2]
    th = np.arctan2(w @ np.sin(states[:, 2]), w @ np.cos(states[:, 2]))
    d = states - np.array([mx[0], mx[1], th])
    d[:, 2] = np.angle(np.exp(1j * d[:, 2]))
    cov = (d * w[:, None]).T @ d
    cov = 0.5 * (cov + cov.T) + 1e-12 * np.eye(3)
    return np.array([mx[0], mx[1], th]), cov
