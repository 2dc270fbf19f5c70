"""Free vs stuck pushes: a learnt force threshold and a logistic classifier on push features.

scikit-learn contract: ``fit(profiles, labels)`` returns self, learned attributes end in ``_``.
A *profile* is one push record: a ``(stamps, force)`` pair (s, N) or any object with
``.stamps`` and ``.force`` (e.g. :class:`robopercept.sim.jenga_push.JengaPush` after decoding).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import roc_auc_score, roc_curve
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from robopercept.core.errors import InvalidInputError
from robopercept.sensors.force import PUSH_FEATURES, push_features

__all__ = [
    "PushThreshold",
    "SlipDetector",
    "balanced_accuracy",
    "best_threshold",
    "profile_features",
]


def profile_features(profiles: Sequence[Any] | np.ndarray, **feature_kw: Any) -> np.ndarray:
    """(N, 3) :func:`~robopercept.sensors.force.push_features` of each profile.

    An (N, 3) feature array is passed through.
    """
    if isinstance(profiles, np.ndarray) and profiles.ndim == 2:
        if profiles.shape[1] != len(PUSH_FEATURES):
            raise InvalidInputError(
                f"feature matrix must be (N, {len(PUSH_FEATURES)}), got {profiles.shape}"
            )
        return profiles.astype(float)
    rows = []
    for k, p in enumerate(profiles):
        if hasattr(p, "stamps") and hasattr(p, "force"):
            t, f = p.stamps, p.force
        else:
            try:
                t, f = p
            except (TypeError, ValueError):
                raise InvalidInputError(
                    f"profile {k} must be a (stamps, force) pair or have .stamps/.force"
                ) from None
        rows.append(push_features(t, f, **feature_kw))
    if not rows:
        raise InvalidInputError("no profiles given")
    return np.vstack(rows)


def balanced_accuracy(truth: np.ndarray, pred: np.ndarray) -> float:
    """Mean of the true-positive and true-negative rates (NaN if a class is absent)."""
    y, p = np.asarray(truth, bool), np.asarray(pred, bool)
    if y.all() or not y.any():
        return float("nan")
    return 0.5 * float(p[y].mean() + (~p[~y]).mean())


def best_threshold(score: np.ndarray, labels: np.ndarray) -> tuple[float, float]:
    """Threshold on ``score`` with the best balanced accuracy (positive: ``score >= it``).

    Ties go to the widest gap between scores; the threshold is the gap's midpoint.

    Returns ``(threshold, balanced_accuracy)``.
    """
    s, y = np.asarray(score, float), np.asarray(labels, bool)
    u = np.unique(s)
    if u.size < 2:
        return float(u[0]) if u.size else float("nan"), float("nan")
    cands = 0.5 * (u[:-1] + u[1:])
    pos, neg = max(int(y.sum()), 1), max(int((~y).sum()), 1)
    # vectorised over candidates: sorted scores, counts below each candidate
    order = np.sort(s[y]), np.sort(s[~y])
    tpr = 1 - np.searchsorted(order[0], cands) / pos
    tnr = np.searchsorted(order[1], cands) / neg
    ba = 0.5 * (tpr + tnr)
    gap = u[1:] - u[:-1]
    best = np.flatnonzero(ba >= ba.max() - 1e-12)
    i = best[np.argmax(gap[best])]
    return float(cands[i]), float(ba[i])


class PushThreshold(ClassifierMixin, BaseEstimator):
    """Learn when a push is stuck (label 1) from its force profile.

    Parameters
    ----------
    C : float
        Inverse L2 regularisation of the logistic regression on the standardised features.
    contact_on, at_time, slope_window : float
        Passed to :func:`~robopercept.sensors.force.push_features`.

    Attributes
    ----------
    threshold_ : float
        N; the peak-force threshold with the best balanced accuracy on the training pushes
        (what :class:`~robopercept.sensors.force.AbortMonitor` aborts on).
    train_balanced_accuracy_ : float
        Of ``threshold_`` on the training pushes.
    model_ : sklearn Pipeline
        Scaler + logistic regression on all features (``predict_proba``).
    """

    def __init__(
        self,
        C: float = 1.0,
        contact_on: float = 0.03,
        at_time: float = 0.2,
        slope_window: float = 0.1,
    ) -> None:
        self.C = C
        self.contact_on = contact_on
        self.at_time = at_time
        self.slope_window = slope_window

    def _features(self, profiles: Sequence[Any] | np.ndarray) -> np.ndarray:
        return profile_features(
            profiles,
            contact_on=self.contact_on,
            at_time=self.at_time,
            slope_window=self.slope_window,
        )

    def fit(self, profiles: Sequence[Any] | np.ndarray, labels: Sequence[int]) -> PushThreshold:
        """Fit on push profiles and their labels (1 = stuck, 0 = free)."""
        x = self._features(profiles)
        y = np.asarray(labels).astype(int).ravel()
        if y.shape[0] != x.shape[0]:
            raise InvalidInputError(f"{x.shape[0]} profiles but {y.shape[0]} labels")
        if not set(np.unique(y)) <= {0, 1} or np.unique(y).size < 2:
            raise InvalidInputError("labels must contain both 0 (free) and 1 (stuck)")
        self.classes_ = np.array([0, 1])
        self.threshold_, self.train_balanced_accuracy_ = best_threshold(x[:, 0], y == 1)
        self.model_ = make_pipeline(
            StandardScaler(), LogisticRegression(C=self.C, class_weight="balanced")
        ).fit(x, y)
        return self

    def predict_proba(self, profiles: Sequence[Any] | np.ndarray) -> np.ndarray:
        """(N, 2) probabilities of free and stuck from all features."""
        return self.model_.predict_proba(self._features(profiles))

    def decision_function(self, profiles: Sequence[Any] | np.ndarray) -> np.ndarray:
        """(N,) logistic scores (> 0 = stuck)."""
        return self.model_.decision_function(self._features(profiles))

    def predict(self, profiles: Sequence[Any] | np.ndarray) -> np.ndarray:
        """(N,) 0/1 from the logistic model."""
        return (self.decision_function(profiles) > 0).astype(int)

    def predict_threshold(self, profiles: Sequence[Any] | np.ndarray) -> np.ndarray:
        """(N,) 0/1 from the learnt peak-force threshold alone."""
        return (self._features(profiles)[:, 0] >= self.threshold_).astype(int)

    def roc(
        self, profiles: Sequence[Any] | np.ndarray, labels: Sequence[int]
    ) -> dict[str, np.ndarray | float]:
        """ROC of the logistic score on (held-out) pushes: ``fpr``, ``tpr``, ``thresholds``, ``auc``."""
        s = self.decision_function(profiles)
        y = np.asarray(labels).astype(int)
        fpr, tpr, thr = roc_curve(y, s)
        return {"fpr": fpr, "tpr": tpr, "thresholds": thr, "auc": float(roc_auc_score(y, s))}


class SlipDetector(ClassifierMixin, BaseEstimator):
    """Learn, per force sample, whether a pushed object has started to slide.

    A logistic regression on the causal :func:`~robopercept.sensors.force.slip_features`
    of the samples from contact onset to ``after`` s past the recorded motion onset (label 1
    from the onset on). :meth:`predict_onset` returns the first stamp with ``confirm``
    consecutive "sliding" samples: a decision the robot could have made live.

    Parameters
    ----------
    C : float
        Inverse L2 regularisation.
    cutoff_hz : float
        Causal low-pass of the force.
    confirm : int
        Consecutive sliding samples before an onset is declared.
    after : float
        s of sliding samples per push used for training.
    """

    def __init__(
        self, C: float = 1.0, cutoff_hz: float = 30.0, confirm: int = 2, after: float = 0.3
    ) -> None:
        self.C = C
        self.cutoff_hz = cutoff_hz
        self.confirm = confirm
        self.after = after

    def _x(
        self, stamps: np.ndarray, force: np.ndarray, contact: float, offset: float
    ) -> np.ndarray:
        from robopercept.sensors.force import slip_features

        return slip_features(stamps, force, contact, offset=offset, cutoff_hz=self.cutoff_hz)

    def fit(self, records: Sequence[tuple[Any, ...]], onsets: Sequence[float]) -> SlipDetector:
        """Fit on push records and their recorded motion onsets.

        ``records`` are ``(stamps, force, contact_stamp, offset)`` tuples, ``onsets`` the
        recorded motion onset (s) of each.
        """
        xs, ys = [], []
        for (t, f, contact, offset), onset in zip(records, onsets, strict=True):
            t = np.asarray(t, float)
            sel = (t >= contact) & (t <= onset + self.after)
            xs.append(self._x(t, f, contact, offset)[sel])
            ys.append((t[sel] >= onset).astype(int))
        x, y = np.vstack(xs), np.concatenate(ys)
        if np.unique(y).size < 2:
            raise InvalidInputError("training pushes need samples before and after motion onset")
        self.classes_ = np.array([0, 1])
        self.model_ = make_pipeline(
            StandardScaler(), LogisticRegression(C=self.C, class_weight="balanced")
        ).fit(x, y)
        return self

    def predict_samples(
        self, stamps: np.ndarray, force: np.ndarray, contact: float, offset: float = 0.0
    ) -> np.ndarray:
        """(N,) 0/1 per sample (1 = sliding); 0 before contact."""
        t = np.asarray(stamps, float)
        p = self.model_.predict(self._x(t, force, contact, offset)).astype(int)
        p[t < contact] = 0
        return p

    def predict_onset(
        self, stamps: np.ndarray, force: np.ndarray, contact: float, offset: float = 0.0
    ) -> float | None:
        """Stamp (s) at which sliding is declared, or None."""
        p = self.predict_samples(stamps, force, contact, offset).astype(bool)
        k = self.confirm
        run = np.convolve(p, np.ones(k, int), mode="full")[: p.size] >= k
        hit = np.flatnonzero(run)
        return float(np.asarray(stamps, float)[hit[0]]) if hit.size else None
