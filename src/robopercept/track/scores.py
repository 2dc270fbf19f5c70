"""Detector scores on a common scale: the rank of a score among a reference set of scores.

Detectors disagree on what a score means (MOTChallenge det.txt files hold 0-139 or negative
values, SORT's Faster R-CNN file thresholded probabilities 0.5-1, others raw logits), so
thresholds on the raw score do not transfer between detectors. The empirical distribution
function of the detector's own scores does: ``q(s)`` = fraction of the reference scores
``<= s``, in [0, 1], invariant to any increasing transform of the scores.
"""

from __future__ import annotations

import numpy as np

from robopercept.core.errors import InvalidInputError

__all__ = ["ScoreQuantiles"]


class ScoreQuantiles:
    """Empirical distribution of detector scores, bounded in memory.

    Parameters
    ----------
    reference : array_like, optional
        Scores defining the distribution (e.g. every score of a detection file). Without one,
        :meth:`update` builds it from the scores seen so far.
    capacity : int
        Maximum number of stored (value, weight) pairs; beyond it the distribution is resampled
        to ``capacity / 2`` equal-weight quantiles, so it is exact for up to ``capacity``
        scores and within about ``2 / capacity`` afterwards (tested: < 0.01 at 512).
    """

    def __init__(self, reference: np.ndarray | None = None, capacity: int = 1024) -> None:
        if capacity < 2:
            raise InvalidInputError(f"ScoreQuantiles: expected capacity >= 2, got {capacity}")
        self.capacity = int(capacity)
        self._v = np.zeros(0)
        self._w = np.zeros(0)
        if reference is not None:
            ref = np.asarray(reference, dtype=np.float64).ravel()
            if not len(ref):
                raise InvalidInputError("ScoreQuantiles: the reference scores are empty")
            self.update(ref)

    @property
    def count(self) -> float:
        """Number of scores the distribution was built from."""
        return float(self._w.sum())

    def update(self, scores: np.ndarray) -> None:
        """Add ``scores (N,)`` to the distribution (non-finite scores are rejected)."""
        x = np.asarray(scores, dtype=np.float64).ravel()
        if not len(x):
            return
        if not np.all(np.isfinite(x)):
            bad = x[~np.isfinite(x)][0]
            raise InvalidInputError(f"ScoreQuantiles: scores must be finite, got {bad}")
        v = np.concatenate([self._v, x])
        w = np.concatenate([self._w, np.ones(len(x))])
        order = np.argsort(v, kind="stable")
        v, w = v[order], w[order]
        if len(v) > self.capacity:  # resample to capacity/2 equal-weight quantile points
            m = self.capacity // 2
            cum = np.cumsum(w)
            total = cum[-1]
            at = np.searchsorted(cum, (np.arange(m) + 0.5) * total / m, side="left")
            v, w = v[np.minimum(at, len(v) - 1)], np.full(m, total / m)
        self._v, self._w = v, w

    def __call__(self, scores: np.ndarray) -> np.ndarray:
        """Quantiles ``(N,)`` in [0, 1] of ``scores (N,)``.

        The weight fraction of reference scores ``<= s``; 1 for every score when the reference
        is empty.
        """
        x = np.asarray(scores, dtype=np.float64)
        total = self._w.sum()
        if total <= 0:
            return np.ones_like(x)
        cum = np.concatenate([[0.0], np.cumsum(self._w)])
        return cum[np.searchsorted(self._v, x, side="right")] / total
