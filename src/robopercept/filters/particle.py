"""Particle filter pieces over log-weights: resampling schemes, ESS-triggered resampling,
roughening, and a likelihood update that survives an all-zero likelihood."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

import numpy as np

from robopercept.core.errors import InvalidInputError, ShapeError
from robopercept.core.status import Status
from robopercept.core.validate import as_array
from robopercept.types.gaussian import logsumexp

__all__ = [
    "ParticleFilter",
    "effective_sample_size",
    "multinomial_resample",
    "normalize_log_weights",
    "pf_update",
    "resample",
    "residual_resample",
    "roughen",
    "stratified_resample",
    "systematic_resample",
]


def normalize_log_weights(lw: np.ndarray) -> np.ndarray:
    """Shift log-weights so that ``sum(exp(lw)) == 1`` (uniform if all are ``-inf``)."""
    lw = np.asarray(lw, dtype=np.float64)
    if not np.any(np.isfinite(lw)):
        return np.full(lw.shape, -np.log(max(lw.size, 1)))
    return lw - logsumexp(lw)


def effective_sample_size(lw: np.ndarray) -> float:
    """``1 / sum(w^2)`` of the normalised weights."""
    w = np.exp(normalize_log_weights(lw))
    return float(1.0 / np.sum(w * w))


def _positions(m: int, u: np.ndarray) -> np.ndarray:
    return (np.arange(m) + u) / m


def _search(w: np.ndarray, pos: np.ndarray) -> np.ndarray:
    c = np.cumsum(w)
    c[-1] = 1.0
    return np.minimum(np.searchsorted(c, pos, side="right"), len(w) - 1)


def systematic_resample(w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices ``(M,)``: one uniform offset, evenly spaced positions (lowest variance)."""
    return _search(w, _positions(len(w), rng.random()))


def stratified_resample(w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices ``(M,)``: one uniform draw inside each of M equal strata."""
    return _search(w, _positions(len(w), rng.random(len(w))))


def multinomial_resample(w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return _search(w, np.sort(rng.random(len(w))))


def residual_resample(w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices ``(M,)``: ``floor(M w)`` copies, the remainder drawn multinomially."""
    m = len(w)
    n = np.floor(m * w).astype(np.int64)
    idx = np.repeat(np.arange(m), n)
    k = m - len(idx)
    if k:
        r = m * w - n
        r = r / r.sum()
        idx = np.concatenate([idx, _search(r, np.sort(rng.random(k)))])
    return idx


_SCHEMES = {
    "systematic": systematic_resample,
    "stratified": stratified_resample,
    "multinomial": multinomial_resample,
    "residual": residual_resample,
}


def resample(lw: np.ndarray, rng: np.random.Generator, method: str = "systematic") -> np.ndarray:
    """Resampling indices from log-weights with the named scheme."""
    if method not in _SCHEMES:
        raise InvalidInputError(f"method: expected one of {sorted(_SCHEMES)}, got {method!r}")
    return _SCHEMES[method](np.exp(normalize_log_weights(lw)), rng)


def roughen(states: np.ndarray, rng: np.random.Generator, k: float = 0.2) -> np.ndarray:
    """Gordon's roughening: add ``N(0, (k E M^(-1/D))^2)`` jitter, E the per-dimension spread."""
    m, d = states.shape
    e = states.max(axis=0) - states.min(axis=0)
    return states + rng.normal(size=states.shape) * (k * e * m ** (-1.0 / d))


def pf_update(lw: np.ndarray, loglik: np.ndarray) -> tuple[np.ndarray, Status]:
    """Add per-particle log-likelihoods. NaN likelihoods count as zero. If every particle gets
    zero likelihood the measurement is ignored (weights unchanged) and the status says so."""
    loglik = np.asarray(loglik, dtype=np.float64)
    if loglik.shape not in ((), lw.shape):  # reliability D30: a raw numpy broadcasting error
        raise ShapeError(
            f"log-likelihoods: expected one per particle, shape {lw.shape}, got {loglik.shape}"
        )
    ll = np.where(np.isnan(loglik), -np.inf, loglik)
    new = lw + ll
    inf = np.isposinf(new)
    if inf.any():  # infinitely likely particles share the weight (was NaN weights, status ok)
        new = np.where(inf, 0.0, -np.inf)
    if not np.any(np.isfinite(new)):
        return lw, Status.ALL_ZERO_LIKELIHOOD
    return normalize_log_weights(new), Status.OK


class ParticleFilter:
    """States ``(M, D)`` with log-weights; resamples when ESS < ``ess_threshold * M``."""

    def __init__(
        self,
        states: np.ndarray,
        rng: np.random.Generator,
        method: str = "systematic",
        ess_threshold: float = 0.5,
        roughening: float = 0.0,
    ) -> None:
        self.states = as_array(states, "states").copy()
        if self.states.ndim != 2 or len(self.states) == 0:
            raise InvalidInputError(f"states: expected (M, D) with M >= 1, got {self.states.shape}")
        if method not in _SCHEMES:  # else only the first resampling would say so
            raise InvalidInputError(f"method: expected one of {sorted(_SCHEMES)}, got {method!r}")
        self.log_weights = np.full(len(self.states), -np.log(len(self.states)))
        self.rng, self.method = rng, method
        self.ess_threshold, self.roughening = ess_threshold, roughening
        self.status: Counter[str] = Counter()

    def predict(self, sample: Callable[[np.ndarray, np.random.Generator], np.ndarray]) -> None:
        self.states = sample(self.states, self.rng)

    def update(self, loglik: Callable[[np.ndarray], np.ndarray]) -> Status:
        self.log_weights, st = pf_update(self.log_weights, loglik(self.states))
        self.status[st] += 1
        if effective_sample_size(self.log_weights) < self.ess_threshold * len(self.states):
            idx = resample(self.log_weights, self.rng, self.method)
            self.states = self.states[idx]
            if self.roughening > 0:
                self.states = roughen(self.states, self.rng, self.roughening)
            self.log_weights = np.full(len(idx), -np.log(len(idx)))
            self.status["resampled"] += 1
        return st

    @property
    def weights(self) -> np.ndarray:
        return np.exp(normalize_log_weights(self.log_weights))

    @property
    def ess(self) -> float:
        return effective_sample_size(self.log_weights)
