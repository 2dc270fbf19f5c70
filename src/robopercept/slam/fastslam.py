"""FastSLAM 1.0 and 2.0, vectorised over particles (arrays particles x landmarks).

Each particle carries a pose and one 2-D EKF per landmark: ``mu (M, C, 2)``, ``Sigma (M, C, 2,
2)``. There are no per-particle Python loops: every step works on whole ``(M, ...)`` arrays.

* FastSLAM 1.0 samples the pose from the motion model and weights by the measurement
  likelihood ``N(z; h(x, mu), H_m Sigma H_m^T + R)``.
* FastSLAM 2.0 samples the pose from the proposal that includes the current measurements
  (Montemerlo et al. 2003): with the predicted pose ``x^`` and process noise ``P``, measurement
  Jacobians ``H_x`` and innovation covariances ``Q = H_m Sigma H_m^T + R``, the proposal is
  ``N(x^ + Sigma_x b, Sigma_x)`` with ``A = sum H_x^T Q^-1 H_x``, ``b = sum H_x^T Q^-1 y`` and
  ``Sigma_x = (I + P A)^-1 P`` (no inverse of a possibly singular ``P``); the weight is the
  marginal likelihood ``N(y; 0, H_x P H_x^T + Q)``, evaluated with the matrix determinant lemma.

Known association uses the sightings' ids; unknown association picks, per particle, the
maximum-likelihood landmark and starts a new one when that likelihood is below
``new_landmark_logp``.
"""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace
from typing import Any

import numpy as np
from scipy.stats import chi2

from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.filters.particle import effective_sample_size, normalize_log_weights, resample
from robopercept.geometry.angles import wrap_angle
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.slam._common import (
    DelayedInit,
    Progress,
    circular_mean_pose,
    initial_covariance,
)
from robopercept.slam._driver import drive, usable_sightings
from robopercept.slam.models import OdometryMotionModel, RangeBearingModel
from robopercept.slam.result import SlamResult
from robopercept.types import Landmarks, ParticleSet, Trajectory

__all__ = ["FastSlam", "fastslam"]

_LOG2PI = np.log(2.0 * np.pi)


def _inv2(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse and log-determinant of ``(..., 2, 2)`` SPD matrices (closed form)."""
    a, b, c, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
    det = a * d - b * c
    inv = np.empty_like(S)
    inv[..., 0, 0], inv[..., 0, 1] = d / det, -b / det
    inv[..., 1, 0], inv[..., 1, 1] = -c / det, a / det
    return inv, np.log(det)


def _chol3(S: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors ``(M, 3, 3)`` of symmetric PSD ``S (M, 3, 3)``, closed form.

    A pivot that round-off left <= 0 gives a zero column (the PSD limit), as clipping the
    eigenvalues would. Batched ``np.linalg.eigh`` on 3 x 3 blocks cost 0.4 ms per call at
    300 particles, a third of a FastSLAM 2.0 step on MRCLAM; this is ~40 us (measured 36 vs
    717 us, same run).
    """
    a00, a10, a11 = S[:, 0, 0], S[:, 1, 0], S[:, 1, 1]
    a20, a21, a22 = S[:, 2, 0], S[:, 2, 1], S[:, 2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        l00 = np.sqrt(np.maximum(a00, 0.0))
        i0 = np.where(l00 > 0, 1.0 / l00, 0.0)
        l10, l20 = a10 * i0, a20 * i0
        l11 = np.sqrt(np.maximum(a11 - l10 * l10, 0.0))
        i1 = np.where(l11 > 0, 1.0 / l11, 0.0)
        l21 = (a21 - l20 * l10) * i1
        l22 = np.sqrt(np.maximum(a22 - l20 * l20 - l21 * l21, 0.0))
    L = np.zeros_like(S)
    L[:, 0, 0], L[:, 1, 0], L[:, 2, 0] = l00, l10, l20
    L[:, 1, 1], L[:, 2, 1], L[:, 2, 2] = l11, l21, l22
    return L


def _quad(y: np.ndarray, Ai: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...ij,...j->...", y, Ai, y)


def _range_bearing_kernels() -> Any | None:
    """The compiled kernels of :mod:`robopercept.slam._fastslam_kernels`, or None without numba."""
    from robopercept.core.jit import optional_kernel, use_numba

    if not use_numba():  # the module imports numba itself
        return None
    from robopercept.slam import _fastslam_kernels as k

    return SimpleNamespace(**{name: optional_kernel(k.__name__, name) for name in k.__all__})


class FastSlam:
    """Particle set for FastSLAM; :func:`fastslam` runs it over a :class:`SlamLog`."""

    def __init__(
        self,
        start: np.ndarray,
        n_particles: int,
        version: int,
        motion: OdometryMotionModel,
        sensor: RangeBearingModel,
        rng: np.random.Generator,
        capacity: int = 16,
        initial_cov: np.ndarray | None = None,
    ) -> None:
        if version not in (1, 2):
            raise InvalidInputError(f"version: expected 1 or 2, got {version}")
        if n_particles < 1:
            raise InvalidInputError(f"n_particles: expected >= 1, got {n_particles}")
        if sensor.dim != 2:
            raise InvalidInputError(f"sensor: expected 2-D measurements, got dim {sensor.dim}")
        self.M, self.version = n_particles, version
        self.motion, self.sensor, self.rng = motion, sensor, rng
        #: landmark dimension: 2 (planar points) or 3 (``sensor.landmark_dim``, e.g. pixels)
        self.ld = ld = int(getattr(sensor, "landmark_dim", 2))
        self.X = rng.multivariate_normal(
            start, initial_covariance(initial_cov), size=n_particles, method="eigh"
        )
        self.lw = np.full(n_particles, -np.log(n_particles))
        self.mu = np.zeros((n_particles, capacity, ld))
        self.Sg = np.zeros((n_particles, capacity, ld, ld))
        self.has = np.zeros((n_particles, capacity), dtype=bool)
        self.n_lm = np.zeros(n_particles, dtype=np.int64)
        self.gate_streak = np.zeros(capacity, dtype=np.int64)
        self.gate_patience = 5
        self.new_d2 = np.inf  # unknown association: also start a new landmark beyond this NIS
        self.counters: Counter[str] = Counter()
        self._Xhat: np.ndarray | None = None
        self._Pm: np.ndarray | None = None
        self.gate = float(chi2.ppf(0.999, 2))
        self.landmark_var = 0.0
        #: compiled range-bearing kernels (``[fast]`` extra), None: the numpy path
        self._kernels = _range_bearing_kernels() if type(sensor) is RangeBearingModel else None

    # -- storage ---------------------------------------------------------------------------
    def reserve(self, c: int) -> None:
        cap = self.mu.shape[1]
        if c <= cap:
            return
        new = max(c, 2 * cap)
        pad = new - cap
        ld = self.ld
        self.mu = np.concatenate([self.mu, np.zeros((self.M, pad, ld))], axis=1)
        self.Sg = np.concatenate([self.Sg, np.zeros((self.M, pad, ld, ld))], axis=1)
        self.has = np.concatenate([self.has, np.zeros((self.M, pad), dtype=bool)], axis=1)
        self.gate_streak = np.concatenate([self.gate_streak, np.zeros(pad, dtype=np.int64)])

    # -- motion ----------------------------------------------------------------------------
    def predict(self, u: np.ndarray, dt: float) -> None:
        if self.version == 1:
            self.X = self.motion.sample(self.X, u, dt, self.rng)
            return
        self._Xhat = self.motion.predict(self.X, u)
        self._Pm = self.motion.state_cov(self.X, u, dt)
        self.X = self._Xhat  # until sampled

    def _sample_proposal(self, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2)) + 1e-12 * np.eye(3)
        e = self.rng.normal(size=(self.M, 3))
        out = mean + np.einsum("mij,mj->mi", _chol3(cov), e)
        out[:, 2] = wrap_angle(out[:, 2])
        return out

    # -- measurement pieces, all over (N,) flattened particle x sighting pairs ----------------
    def _innov(
        self, X: np.ndarray, mu: np.ndarray, Sg: np.ndarray, z: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        zh = self.sensor.predict(X, mu)
        Hx, Hm = self.sensor.jacobians(X, mu)
        Q = Hm @ Sg @ np.swapaxes(Hm, 1, 2) + self.sensor.R
        Qi, logdet = _inv2(Q)
        return self.sensor.residual(z, zh), Hx, Hm, Q, Qi, logdet

    def _proposal(
        self, y: np.ndarray, Hx: np.ndarray, Qi: np.ndarray, logdetQ: np.ndarray, mask: np.ndarray
    ) -> np.ndarray:
        """Fold sightings ``(M, K)`` (where ``mask``) into the FastSLAM 2.0 proposal; returns the
        marginal log-likelihood per particle ``(M,)``."""
        assert self._Xhat is not None and self._Pm is not None
        if self._kernels is not None:
            A, b, sums = np.empty((self.M, 3, 3)), np.empty((self.M, 3)), np.empty((self.M, 3))
            self._kernels.accumulate_proposal(y, Hx, Qi, logdetQ, mask, A, b, sums)
            yQy, sum_logdet, count = sums[:, 0], sums[:, 1], sums[:, 2]
        else:
            w = mask[..., None, None]
            HtQi = np.swapaxes(Hx, -1, -2) @ Qi  # (M, K, 3, 2)
            A = np.sum(np.where(w, HtQi @ Hx, 0.0), axis=1)  # (M, 3, 3)
            b = np.sum(np.where(mask[..., None], np.einsum("mkij,mkj->mki", HtQi, y), 0.0), axis=1)
            yQy = np.sum(np.where(mask, _quad(y, Qi), 0.0), axis=1)
            sum_logdet = np.sum(np.where(mask, logdetQ, 0.0), axis=1)
            count = mask.sum(axis=1)
        P = self._Pm
        IPA = np.eye(3) + P @ A
        Sx = np.linalg.solve(IPA, P)
        Sx = 0.5 * (Sx + np.swapaxes(Sx, 1, 2))
        _, logdet_ipa = np.linalg.slogdet(IPA)
        ll = -0.5 * (yQy - _quad(b, Sx)) - 0.5 * (sum_logdet + logdet_ipa)
        ll -= count * _LOG2PI
        mean = self._Xhat + np.einsum("mij,mj->mi", Sx, b)
        mean[:, 2] = wrap_angle(mean[:, 2])
        self._Xhat, self._Pm = mean, Sx
        return ll

    def _update_landmarks(
        self,
        rows: np.ndarray,
        cols: np.ndarray,
        z: np.ndarray,
        pre: tuple[np.ndarray, ...] | None = None,
    ) -> np.ndarray:
        """EKF update of landmark ``cols`` in particles ``rows`` (flat, unique pairs) with ``z``
        at the current poses; returns the log-likelihood per pair. ``pre`` = ``(y, H_m, Q^-1,
        log det Q)`` of these pairs when the caller already has them at the current poses."""
        mu, Sg = self.mu[rows, cols], self.Sg[rows, cols]
        if pre is None:
            y, _, Hm, _, Qi, logdet = self._innov(self.X[rows], mu, Sg, z)
        else:
            y, Hm, Qi, logdet = pre
        K = Sg @ np.swapaxes(Hm, 1, 2) @ Qi
        self.mu[rows, cols] = mu + np.einsum("nij,nj->ni", K, y)
        IKH = np.eye(self.ld) - K @ Hm
        S = IKH @ Sg @ np.swapaxes(IKH, 1, 2) + K @ self.sensor.R @ np.swapaxes(K, 1, 2)
        if self.landmark_var > 0:
            S = S + self.landmark_var * np.eye(self.ld)
        self.Sg[rows, cols] = 0.5 * (S + np.swapaxes(S, 1, 2))
        return -0.5 * (_quad(y, Qi) + logdet) - _LOG2PI

    def _init_landmarks(self, rows: np.ndarray, cols: np.ndarray, z: np.ndarray) -> None:
        m, J = self.sensor.inverse(self.X[rows], z)
        self.mu[rows, cols] = m
        self.Sg[rows, cols] = J @ self.sensor.R @ np.swapaxes(J, 1, 2)
        self.has[rows, cols] = True
        self.n_lm[rows] = np.maximum(self.n_lm[rows], cols + 1)

    # -- known association -----------------------------------------------------------------
    def observe_known(self, cols: np.ndarray, z: np.ndarray, new: np.ndarray) -> None:
        """Sightings of landmark columns ``cols (K,)`` (unique) with ``z (K, 2)``; ``new (K,)``
        marks landmarks to initialise now (seen for the first time).

        Per particle, a sighting whose NIS exceeds ``self.gate`` is an outlier: it neither moves
        the proposal nor updates the landmark, and it contributes the likelihood at the gate.
        """
        M = self.M
        old = ~new
        if old.any():
            oc, oz = cols[old], z[old]
            k = len(oc)
            sh = (M, k)
            fs2 = self.version == 2 and self._Xhat is not None
            # outliers are judged against the whole belief (particle spread + own noise), not
            # one particle's: a particle that is merely far off must still be pulled back
            Xs = self._Xhat if fs2 else self.X
            Pc = circular_mean_pose(Xs, np.exp(self.lw))[1]  # type: ignore[arg-type]
            if self._kernels is not None:
                y, Hx, Qi, logdet, d2, ldt = (
                    np.empty((*sh, 2)),
                    np.empty((*sh, 2, 3)),
                    np.empty((*sh, 2, 2)),
                    np.empty(sh),
                    np.empty(sh),
                    np.empty(sh),
                )
                self._kernels.gated_innovations(
                    Xs,
                    self._Pm if fs2 else Pc[None],
                    fs2,
                    Pc,
                    self.mu,
                    self.Sg,
                    oc,
                    oz,
                    self.sensor.R,
                    self.gate,
                    y,
                    Hx,
                    Qi,
                    logdet,
                    d2,
                    ldt,
                )
            else:
                y, Hx, Hm, Q, Qi, logdet = self._innov(
                    np.repeat(Xs, k, axis=0),
                    self.mu[:, oc].reshape(-1, self.ld),
                    self.Sg[:, oc].reshape(-1, self.ld, self.ld),
                    np.tile(oz, (M, 1)),
                )
                Pown = np.repeat(self._Pm, k, axis=0) if fs2 else np.zeros((M * k, 3, 3))  # type: ignore[arg-type]
                HxT = np.swapaxes(Hx, 1, 2)
                ldt = _inv2(Hx @ Pown @ HxT + Q)[1]
                d2 = _quad(y, _inv2(Hx @ (Pown + Pc) @ HxT + Q)[0]).reshape(sh)
            inl = d2 <= self.gate
            # a landmark whose sightings the belief keeps rejecting means the belief is wrong,
            # not the sensor: after `gate_patience` rejected steps in a row, accept the sighting
            w = np.exp(self.lw)
            rejected = w @ ~inl > 0.5
            self.reserve(int(oc.max()) + 1)
            streak = self.gate_streak[oc]
            force = rejected & (streak >= self.gate_patience)
            inl[:, force] = True
            self.gate_streak[oc] = np.where(rejected & ~force, streak + 1, 0)
            self.counters["gate_overridden"] += int(force.sum())
            self.counters["gated"] += int((~inl).sum())
            pen = np.sum(np.where(inl, 0.0, -0.5 * (self.gate + ldt.reshape(sh)) - _LOG2PI), axis=1)
            if fs2:
                ll = self._proposal(
                    y.reshape(*sh, 2),
                    Hx.reshape(*sh, 2, 3),
                    Qi.reshape(*sh, 2, 2),
                    logdet.reshape(sh),
                    inl,
                )
                self.X = self._sample_proposal(self._Xhat, self._Pm)  # type: ignore[arg-type]
                self._Xhat = None
            else:
                ll = np.zeros(M)
            flat = np.flatnonzero(inl.ravel())
            rows, cc = flat // k, oc[flat % k]
            if self._kernels is not None:
                l1 = np.empty(len(flat))
                lv = float(self.landmark_var)
                self._kernels.update_landmarks(
                    self.X, rows, cc, oz[flat % k], self.mu, self.Sg, self.sensor.R, lv, l1
                )
            else:
                # FastSLAM 1.0 keeps the poses the innovations were computed at: reuse them
                pre = None if fs2 else (y[flat], Hm[flat], Qi[flat], logdet[flat])
                l1 = self._update_landmarks(rows, cc, oz[flat % k], pre)
            if self.version == 1:
                ll = ll + np.bincount(rows, weights=l1, minlength=M)
            self._reweight(ll + pen)
        if new.any():
            self._sample_if_pending()
            nc, nz = cols[new], z[new]
            self.reserve(int(nc.max()) + 1)
            self._init_landmarks(
                np.repeat(np.arange(M), len(nc)), np.tile(nc, M), np.tile(nz, (M, 1))
            )

    def set_landmark(self, col: int, mu: np.ndarray, Sg: np.ndarray) -> None:
        """Set landmark column ``col`` in every particle: means ``(M, ld)``, covariances
        ``(M, ld, ld)``."""
        self.reserve(col + 1)
        self.mu[:, col], self.Sg[:, col] = mu, 0.5 * (Sg + np.swapaxes(Sg, 1, 2))
        self.has[:, col] = True
        self.n_lm = np.maximum(self.n_lm, col + 1)

    def _sample_if_pending(self) -> None:
        if self.version == 2 and self._Xhat is not None:
            self.X = self._sample_proposal(self._Xhat, self._Pm)  # type: ignore[arg-type]
            self._Xhat = None

    def end_step(self) -> None:
        """Close a step: sample any pending FastSLAM 2.0 pose from the motion model."""
        self._sample_if_pending()

    # -- unknown association ---------------------------------------------------------------
    def observe_unknown(self, z: np.ndarray, new_landmark_logp: float) -> np.ndarray:
        """One sighting without identity: per particle, maximum-likelihood association over its
        landmarks, or a new landmark when the best log-likelihood is below the threshold.
        Returns the landmark column each particle assigned it to ``(M,)``."""
        M = self.M
        C = max(int(self.n_lm.max()), 1)
        if self.version == 2 and self._Xhat is None:  # pose already sampled in this step
            self._Xhat, self._Pm = self.X.copy(), np.zeros((M, 3, 3)) + 1e-10 * np.eye(3)
        X = self._Xhat if self.version == 2 else self.X
        Xr = np.repeat(X, C, axis=0)
        y, Hx, Hm, Q, Qi, logdet = self._innov(
            Xr,
            self.mu[:, :C].reshape(-1, self.ld),
            self.Sg[:, :C].reshape(-1, self.ld, self.ld),
            np.tile(z, (M * C, 1)),
        )
        if self.version == 2:  # associate under the predicted pose's uncertainty too
            Pm = np.repeat(self._Pm, C, axis=0)  # type: ignore[arg-type]
            Si, ld = _inv2(Hx @ Pm @ np.swapaxes(Hx, 1, 2) + Q)
        else:
            Si, ld = Qi, logdet
        d2_all = _quad(y, Si).reshape(M, C)
        ll_all = (-0.5 * d2_all - 0.5 * ld.reshape(M, C)) - _LOG2PI
        ll_all = np.where(self.has[:, :C], ll_all, -np.inf)
        best = np.argmax(ll_all, axis=1)
        best_ll = ll_all[np.arange(M), best]
        match = (best_ll >= new_landmark_logp) & (d2_all[np.arange(M), best] <= self.new_d2)
        ll = np.full(M, float(new_landmark_logp))
        if self.version == 2 and match.any():
            sel = np.arange(M) * C + best
            mask = match[:, None]
            ll2 = self._proposal(
                y[sel][:, None], Hx[sel][:, None], Qi[sel][:, None], logdet[sel][:, None], mask
            )
            ll = np.where(match, ll2, ll)
            self.X = self._sample_proposal(self._Xhat, self._Pm)  # type: ignore[arg-type]
            # keep folding later sightings of this step into a fresh proposal around the sample
            self._Xhat, self._Pm = self.X, np.zeros((M, 3, 3)) + 1e-10 * np.eye(3)
        rows = np.flatnonzero(match)
        if len(rows):
            s1 = rows * C + best[rows]
            pre = None if self.version == 2 else (y[s1], Hm[s1], Qi[s1], logdet[s1])
            l1 = self._update_landmarks(rows, best[rows], np.tile(z, (len(rows), 1)), pre)
            if self.version == 1:
                ll[rows] = l1
        newr = np.flatnonzero(~match)
        if len(newr):
            if self.version == 2 and self._Xhat is not None:
                self._sample_if_pending()
            cols = self.n_lm[newr]
            self.reserve(int(cols.max()) + 1)
            self._init_landmarks(newr, cols, np.tile(z, (len(newr), 1)))
            self.counters["new_landmarks"] += len(newr)
            best[newr] = cols
        self._reweight(ll)
        return best

    # -- weights ---------------------------------------------------------------------------
    def _reweight(self, ll: np.ndarray) -> None:
        ll = np.where(np.isnan(ll), -np.inf, ll)
        new = self.lw + ll
        if not np.any(np.isfinite(new)):
            self.counters["all_zero_likelihood"] += 1
            return
        self.lw = normalize_log_weights(new)

    def maybe_resample(self, threshold: float, method: str) -> np.ndarray | None:
        """Resample when ESS < ``threshold * M``; returns the parent indices (or None)."""
        if effective_sample_size(self.lw) >= threshold * self.M:
            return None
        i = resample(self.lw, self.rng, method)
        self.X, self.mu, self.Sg, self.has, self.n_lm = (
            self.X[i],
            self.mu[i],
            self.Sg[i],
            self.has[i],
            self.n_lm[i],
        )
        if self._Xhat is not None:
            self._Xhat, self._Pm = self._Xhat[i], self._Pm[i]  # type: ignore[index]
        self.lw = np.full(self.M, -np.log(self.M))
        self.counters["resampled"] += 1
        return i

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        return circular_mean_pose(self.X, np.exp(self.lw))

    def mean_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Weighted mean landmark positions ``(K, 2)``, covariances ``(K, 2, 2)`` (mean EKF
        covariance plus the spread between particles) and their columns ``(K,)`` for landmarks
        that every particle has (known association)."""
        cols = np.flatnonzero(self.has.all(axis=0))
        w = np.exp(self.lw)
        mu = self.mu[:, cols]
        m = np.einsum("m,mkd->kd", w, mu)
        d = mu - m
        cov = np.einsum("m,mkij->kij", w, self.Sg[:, cols]) + np.einsum("m,mki,mkj->kij", w, d, d)
        return m, cov, cols

    def best(self) -> int:
        return int(np.argmax(self.lw))

    def frame_spread(self) -> tuple[np.ndarray, np.ndarray] | None:
        """How much the particles' maps differ by a rigid motion: per particle the 2-D rigid
        transform ``(tx, ty, theta)`` (about the mean map's centroid) that best aligns its map
        to the weighted mean map, and the weighted covariance ``(3, 3)`` of those transforms
        over particles; with the centroid ``(2,)``. None below two shared landmarks."""
        cols = np.flatnonzero(self.has.all(axis=0))
        if len(cols) < 2:
            return None
        w = np.exp(self.lw)
        P = self.mu[:, cols, :2]  # (M, K, 2): the map's planar frame
        Q = np.einsum("m,mkd->kd", w, P)
        c = Q.mean(axis=0)
        Pc = P - P.mean(axis=1, keepdims=True)
        Qc = Q - c
        cross = np.sum(Pc[..., 0] * Qc[:, 1] - Pc[..., 1] * Qc[:, 0], axis=1)
        dot = np.sum(Pc[..., 0] * Qc[:, 0] + Pc[..., 1] * Qc[:, 1], axis=1)
        th = np.arctan2(cross, dot)  # (M,) rotation particle map -> mean map
        ct, st = np.cos(th), np.sin(th)
        pm = P.mean(axis=1) - c  # particle centroid about c
        t = -np.column_stack([ct * pm[:, 0] - st * pm[:, 1], st * pm[:, 0] + ct * pm[:, 1]])
        g = np.column_stack([t, th])  # transform of each particle's frame, about c
        d = g - w @ g
        return c, np.einsum("m,mi,mj->ij", w, d, d)


class _FastSlamStep:
    """The FastSLAM step over a :class:`FastSlam` particle set: known-association batches
    (duplicates of a landmark in one step in successive batches, delayed initialisation) or
    per-sighting maximum-likelihood association, then resampling; optionally the particles'
    history and ancestry, to trace the final best particle's path."""

    new_landmark_logp = -12.0
    ess_threshold = 0.5
    resample_method = "systematic"

    def __init__(
        self, log: SlamLog, fs: FastSlam, ids: np.ndarray, delayed: DelayedInit, known: bool
    ) -> None:
        self.log, self.fs, self.delayed, self.known = log, fs, delayed, known
        self.col_of = {int(i): c for c, i in enumerate(ids)}
        self.started = np.zeros(max(len(ids), 16), dtype=bool)  # the map's initial capacity
        self.hist: np.ndarray | None = None
        self.anc: np.ndarray | None = None
        self.assoc: np.ndarray | None = None
        # the map frame is unobservable, so a shrinking spread of the particles' frames is
        # particle depletion, not information: the largest frame spread so far is kept and the
        # part the particles lost is added back to the pose covariance (frame_cov=True)
        self.frame_cov = False
        self._frame_env = np.zeros((3, 3))
        self._frame_lost = np.zeros((3, 3))
        self._frame_c = np.zeros(2)

    def keep_path(self, T: int, n: int) -> None:
        """Store every step's particles and parents (and, for unknown association, the column
        every particle gave every sighting, to trace the path's associations back)."""
        self.hist = np.empty((T, n, 3))
        self.anc = np.tile(np.arange(n, dtype=np.int64), (T, 1))
        if not self.known:
            self.assoc = np.full((len(self.log.meas_id), n), -1, dtype=np.int32)

    def predict(self, u: np.ndarray, dt: float) -> None:
        self.fs.predict(u, dt)

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        x, P = self.fs.estimate()
        if not self.frame_cov:
            return x, P
        dx, dy = x[0] - self._frame_c[0], x[1] - self._frame_c[1]
        J = np.array([[1.0, 0.0, -dy], [0.0, 1.0, dx], [0.0, 0.0, 1.0]])
        return x, P + J @ self._frame_lost @ J.T

    def _track_frame(self) -> None:
        fr = self.fs.frame_spread()
        if fr is None:
            return
        self._frame_c, F = fr
        w, V = np.linalg.eigh(F - self._frame_env)
        self._frame_env = self._frame_env + (V * np.maximum(w, 0.0)) @ V.T
        w, V = np.linalg.eigh(self._frame_env - F)
        self._frame_lost = (V * np.maximum(w, 0.0)) @ V.T

    def _observe_known(self, sel: np.ndarray) -> None:
        fs, log, started = self.fs, self.log, self.started
        cols = np.array([self.col_of[int(i)] for i in log.meas_id[sel]], dtype=np.int64)
        z = log.meas_z[sel]
        # duplicates of one landmark in a step are processed in successive batches
        rank = np.zeros(len(cols), dtype=np.int64)
        seen: dict[int, int] = {}
        for n, c in enumerate(cols):
            rank[n] = seen.get(int(c), 0)
            seen[int(c)] = rank[n] + 1
        for r in range(int(rank.max()) + 1):
            bi = np.flatnonzero(rank == r)
            c, zz = cols[bi], z[bi]
            new = ~started[c]
            keep = np.ones(len(c), dtype=bool)
            if new.any():
                if fs.version == 1 or fs._Xhat is None:
                    mean = fs.estimate()[0]
                else:
                    mean = fs._Xhat[np.argmax(fs.lw)]
                for n in np.flatnonzero(new):
                    pt, _ = fs.sensor.inverse(mean, zz[n])
                    if self.delayed.offer(int(c[n]), pt[0]):
                        started[c[n]] = True
                    else:
                        keep[n] = False
            if keep.any():
                fs.observe_known(c[keep], zz[keep], new[keep])

    def update(self, k: int, sightings: np.ndarray) -> None:
        fs = self.fs
        if len(sightings) and self.known:
            self._observe_known(sightings)
        elif len(sightings):
            for i in sightings:
                a_i = fs.observe_unknown(self.log.meas_z[i], self.new_landmark_logp)
                if self.assoc is not None:
                    self.assoc[i] = a_i
        fs.end_step()
        parents = fs.maybe_resample(self.ess_threshold, self.resample_method)
        if self.frame_cov and len(sightings) and self.known:
            self._track_frame()
        if self.hist is not None and self.anc is not None:
            self.hist[k] = fs.X
            if parents is not None:
                self.anc[k] = parents


def fastslam(
    log: SlamLog,
    *,
    motion: OdometryMotionModel | None = None,
    sensor: RangeBearingModel | None = None,
    version: int = 2,
    n_particles: int = 100,
    known_association: bool = True,
    new_landmark_logp: float = -12.0,
    new_landmark_nis: float = np.inf,
    ess_threshold: float = 0.5,
    resample_method: str = "systematic",
    init_sightings: int = 3,
    init_tol: float = 0.3,
    gate_prob: float = 0.999,
    landmark_var: float = 1e-5,
    initial_cov: np.ndarray | None = None,
    trajectory: str = "path",
    frame_cov: bool = True,
    max_path_entries: int = 20_000_000,
    seed: int = 0,
    progress: Progress = None,
) -> SlamResult:
    """Run FastSLAM ``version`` 1 or 2 over ``log``.

    The map is the weighted mean over particles (known association) or the best particle's map
    (unknown association). With ``trajectory="path"`` the trajectory is the path of the final
    best particle (FastSLAM's estimate of the whole path, traced back through the resampling
    ancestry; stored while ``T * n_particles <= max_path_entries``), otherwise the per-step
    weighted mean; the per-step weighted mean and covariance are always in ``result.filtered``.
    ``landmark_var`` (m²) is added to a landmark's covariance at every
    update, so that long runs with thousands of re-observations do not make landmark estimates
    overconfident once particle paths have coalesced (FastSLAM's known degeneracy).
    """
    motion = motion or OdometryMotionModel()
    sensor = sensor or RangeBearingModel()
    rng = make_rng(seed)
    counters: Counter[str] = Counter()
    ok = usable_sightings(log, counters, need_id=known_association)
    ids = np.unique(log.meas_id[ok]) if known_association else np.zeros(0, dtype=np.int64)
    cap = max(len(ids), 16)
    fs = FastSlam(
        log.start, n_particles, version, motion, sensor, rng, capacity=cap, initial_cov=initial_cov
    )
    fs.gate = float(chi2.ppf(gate_prob, 2)) if gate_prob < 1 else np.inf
    fs.landmark_var = landmark_var
    fs.new_d2 = new_landmark_nis
    T = log.steps
    keep_path = trajectory == "path" and T * n_particles <= max_path_entries
    step = _FastSlamStep(log, fs, ids, DelayedInit(init_sightings, init_tol), known_association)
    step.new_landmark_logp, step.ess_threshold = new_landmark_logp, ess_threshold
    step.resample_method = resample_method
    step.frame_cov = frame_cov and known_association
    if keep_path:
        step.keep_path(T, n_particles)
    poses, covs = drive(log, step, ok, progress=progress, every=200)
    delayed, hist, anc, assoc = step.delayed, step.hist, step.anc, step.assoc
    b = log.burst_bounds()
    counters.update(fs.counters)
    counters["sightings_held_for_init"] = delayed.held
    if known_association:
        xy, cov, cols = fs.mean_map()
        lm_ids = ids[cols]
        if step.frame_cov and len(cols):  # the map shares the frame the particles forgot
            J = np.zeros((len(cols), 2, 3))
            J[:, 0, 0] = J[:, 1, 1] = 1.0
            J[:, 0, 2] = -(xy[:, 1] - step._frame_c[1])
            J[:, 1, 2] = xy[:, 0] - step._frame_c[0]
            cov = cov + J @ step._frame_lost @ np.swapaxes(J, 1, 2)
    else:  # columns differ in meaning between particles: report the best particle's map
        j = fs.best()
        cols = np.flatnonzero(fs.has[j])
        xy, cov, lm_ids = fs.mu[j, cols], fs.Sg[j, cols], cols.astype(np.int64)
    lm = Landmarks(lm_ids, xy=xy, cov=cov)
    counters["landmarks_mapped"] = len(cols)
    filtered = Trajectory(log.stamp, poses, cov=covs)
    traj = filtered
    meta_assoc = None
    if hist is not None and anc is not None:
        path = np.empty((T, 3))
        labels = np.full(len(log.meas_id), -1, dtype=np.int64)
        j = fs.best()
        for k in range(T - 1, -1, -1):
            path[k] = hist[k, j]
            j = int(anc[k, j])  # the particle's index during step k (before its resampling)
            if assoc is not None:
                labels[b[k] : b[k + 1]] = assoc[b[k] : b[k + 1], j]
        if assoc is not None:
            meta_assoc = labels
        traj = Trajectory(log.stamp, path, cov=covs)
    return SlamResult(
        f"fastslam{version}",
        traj,
        lm,
        dict(counters),
        meta={
            "particles": n_particles,
            "known_association": known_association,
            "trajectory": "path" if hist is not None else "filtered",
            # unknown association: per sighting, the landmark id it was given on the returned
            # path (-1: screened out); ids are those of ``landmarks``
            "association": meta_assoc,
        },
        filtered=filtered,
        particles=ParticleSet(fs.X.copy(), fs.lw.copy()),
    )
