"""``Gaussian`` and ``ParticleSet``: the two belief representations."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Self

import numpy as np

from robopercept.core.errors import InvalidInputError, ShapeError
from robopercept.core.validate import as_array
from robopercept.types._checks import covariance
from robopercept.types._container import ItemContainer

__all__ = ["Gaussian", "ParticleSet", "logsumexp"]


def logsumexp(a: np.ndarray) -> float:
    """``log(sum(exp(a)))`` of a 1-D array, stable (the max is factored out).

    Equal to ``scipy.special.logsumexp`` (``-inf`` for all ``-inf``, ``inf``/``nan`` passed
    through), ~15x faster on the particle counts of a filter step (its array-API dispatch costs
    ~250 us a call: a quarter of an MCL step).
    """
    a = np.asarray(a, dtype=np.float64)
    m = float(np.max(a)) if a.size else -np.inf
    if not np.isfinite(m):
        return m
    return m + float(np.log(np.sum(np.exp(a - m))))


@dataclass(frozen=True, eq=False)
class Gaussian:
    """Multivariate normal with ``mean (D,)`` and ``cov (D, D)`` (symmetric PSD)."""

    mean: np.ndarray
    cov: np.ndarray

    def __post_init__(self) -> None:
        m = as_array(self.mean, "Gaussian.mean", shape=(None,))
        object.__setattr__(self, "mean", m)
        object.__setattr__(self, "cov", covariance(self.cov, "Gaussian.cov", len(m)))

    @property
    def dim(self) -> int:
        return len(self.mean)

    def mahalanobis2(self, x: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distance of points ``(N, D)`` -> ``(N,)``."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        if x.shape[1] != self.dim:
            raise ShapeError(f"x: expected shape (N, {self.dim}), got {x.shape}")
        d = x - self.mean
        L = np.linalg.cholesky(self.cov)
        z = np.linalg.solve(L, d.T)
        return np.sum(z * z, axis=0)

    def logpdf(self, x: np.ndarray) -> np.ndarray:
        """Log density at points ``(N, D)``."""
        _, logdet = np.linalg.slogdet(self.cov)
        return -0.5 * (self.mahalanobis2(x) + logdet + self.dim * np.log(2.0 * np.pi))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``(n, D)`` samples."""
        return rng.multivariate_normal(self.mean, self.cov, size=n, method="eigh")


@dataclass(eq=False)
class ParticleSet(ItemContainer):
    """M weighted particles: ``states (M, D)`` and unnormalised ``log_weights (M,)``.

    ``-inf`` log-weights (zero weight) are allowed; NaN and ``+inf`` are not. An all ``-inf`` set
    has no normalised weights: :attr:`weights` then returns uniform weights and
    :attr:`degenerate` is True, so filters can detect and recover.
    """

    states: np.ndarray
    log_weights: np.ndarray | None = None

    _items: ClassVar[tuple[str, ...]] = ("states", "log_weights")

    def __post_init__(self) -> None:
        s = np.asarray(self.states, dtype=np.float64)
        if s.ndim != 2:
            raise ShapeError(f"ParticleSet.states: expected shape (M, D), got {s.shape}")
        self.states = as_array(s, "ParticleSet.states")
        m = len(s)
        if self.log_weights is None:
            self.log_weights = np.full(m, -np.log(max(m, 1)))
        lw = as_array(self.log_weights, "ParticleSet.log_weights", shape=(m,), finite=False)
        if np.any(np.isnan(lw)) or np.any(lw == np.inf):
            i = int(np.flatnonzero(np.isnan(lw) | (lw == np.inf))[0])
            raise InvalidInputError(
                f"ParticleSet.log_weights: expected finite or -inf, got {lw[i]} at index {i}"
            )
        self.log_weights = lw

    @classmethod
    def empty(cls, dim: int = 3) -> Self:
        return cls(np.zeros((0, dim)), np.zeros(0))

    @property
    def dim(self) -> int:
        return self.states.shape[1]

    @property
    def degenerate(self) -> bool:
        """True when every weight is zero (all log-weights ``-inf``) or the set is empty."""
        return len(self) == 0 or not np.any(np.isfinite(self.log_weights))

    @property
    def weights(self) -> np.ndarray:
        """Normalised weights ``(M,)`` summing to 1 (uniform for a degenerate set)."""
        m = len(self)
        if self.degenerate:
            return np.full(m, 1.0 / m) if m else np.zeros(0)
        return np.exp(self.log_weights - logsumexp(self.log_weights))

    @property
    def ess(self) -> float:
        """Effective sample size ``1 / sum(w^2)``."""
        w = self.weights
        return float(1.0 / np.sum(w * w)) if len(w) else 0.0

    def mean(self) -> np.ndarray:
        """Weighted mean ``(D,)`` (no angle handling: use a model-aware mean for headings)."""
        if len(self) == 0:
            raise InvalidInputError("ParticleSet.mean: the particle set is empty")
        return self.weights @ self.states

    def cov(self) -> np.ndarray:
        """Weighted covariance ``(D, D)``."""
        w = self.weights
        d = self.states - self.mean()
        return (w[:, None] * d).T @ d
