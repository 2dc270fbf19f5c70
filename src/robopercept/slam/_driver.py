"""The one per-step loop of the filters (DESIGN.md section 8): estimators implement the step.

Every filter in ``slam/`` runs the same schedule over a :class:`SlamLog`: predict with the
odometry between step ``k - 1`` and ``k`` (not at ``k = 0``), update with the usable sightings of
step ``k`` (the log's sightings are sorted by step; :func:`usable_sightings` screens them once),
record the pose estimate, report progress. :func:`drive` owns that order.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import Protocol

import numpy as np

from robopercept.core.threads import serial_blas
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.slam._common import count_gaps, screen

__all__ = ["StepFilter", "drive", "usable_sightings"]


class StepFilter(Protocol):
    """One recursive estimator's step: what :func:`drive` calls, in this order, per step."""

    def predict(self, u: np.ndarray, dt: float) -> None:
        """Propagate with odometry ``u (3,)`` over ``dt`` s."""
        ...

    def update(self, k: int, sightings: np.ndarray) -> None:
        """Incorporate the usable sightings (indices into the log's measurements) of step ``k``."""
        ...

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """Current pose ``(3,)`` and its covariance ``(3, 3)``."""
        ...


def usable_sightings(log: SlamLog, counters: Counter[str], *, need_id: bool = False) -> np.ndarray:
    """Return the mask ``(M,)`` of the sightings a filter may use.

    Usable: finite, positive range (and a landmark id when ``need_id``). What is dropped is
    counted in ``counters``, as are large time gaps.
    """
    ok = screen(log, counters)
    count_gaps(log, counters)
    if need_id:
        counters["unidentified_measurements"] += int(np.sum(log.meas_id < 0))
        ok &= log.meas_id >= 0
    return ok


def drive(
    log: SlamLog,
    step: StepFilter,
    use: np.ndarray,
    *,
    progress: Callable[[int, int], None] | None = None,
    every: int = 500,
) -> tuple[np.ndarray, np.ndarray]:
    """Run ``step`` over every step of ``log``.

    Returns the estimated poses ``(T, 3)`` and their covariances ``(T, 3, 3)``;
    ``progress(done, total)`` is called every ``every`` steps and at the end.
    """
    b = log.burst_bounds()
    T = log.steps
    poses, covs = np.empty((T, 3)), np.empty((T, 3, 3))
    with serial_blas():  # small matrices: BLAS threads only spin (core/threads.py)
        for k in range(T):
            if k:
                step.predict(log.odometry[k - 1], log.stamp[k] - log.stamp[k - 1])
            step.update(k, np.flatnonzero(use[b[k] : b[k + 1]]) + b[k])
            poses[k], covs[k] = step.estimate()
            if progress and k % every == 0:
                progress(k, T)
    if progress:
        progress(T, T)
    return poses, covs
