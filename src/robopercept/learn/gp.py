"""Gaussian-process regression: exact (squared-exponential ARD, Matérn 3/2 and 5/2) with
hyperparameters from the log marginal likelihood and its analytic gradient (L-BFGS with
restarts), per-point noise variances (heteroscedastic GP), Cholesky with jitter escalation
reported in ``status_``, and a sparse approximation (VFE / FITC with inducing points) for n far
beyond 10^4. scikit-learn contract: ``fit(X, y)`` returns self, ``predict(X, return_std=True)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve, lapack, solve_triangular
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.core.status import Status
from robopercept.core.threads import blas_threads_for_idle
from robopercept.core.validate import as_array

__all__ = ["GaussianProcessRegressor", "SparseGPRegressor", "kernel_matrix"]

KERNELS = ("se", "matern32", "matern52")
_LOG_BOUNDS = (-11.5, 11.5)  # e^±11.5 ~ 1e±5
# Below this many training points the hyperparameter search runs BLAS on one thread: on the
# 2-core reference machine OpenBLAS's threads cost more than they gain there (n = 1000: 37 ms
# vs 61 ms median per likelihood evaluation) and make timings erratic; from 2000 on they pay.
_SINGLE_THREAD_BELOW = 1500
# L-BFGS stops when a step improves the negative LML by less than this x |LML| / n nats
_FTOL_NATS = 1e-3


# rows per block of a kernel matrix: a block of temporaries then stays in the 1 MiB L2 cache
# (n = 2000: 41 -> 31 ms per 2000 x 2000 SE matrix; every pass was memory-bound)
_BLOCK_ROWS = 128


def kernel_matrix(
    kind: str, A: np.ndarray, B: np.ndarray, length_scale: np.ndarray, signal_var: float
) -> np.ndarray:
    """Covariance ``(N, M)`` between rows of ``A`` and ``B``."""
    if kind not in KERNELS:
        raise InvalidInputError(f"kernel: expected one of {', '.join(KERNELS)}, got {kind!r}")
    As, Bs = A / length_scale, B / length_scale
    half_a = 0.5 * np.sum(As**2, 1)
    half_b = 0.5 * np.sum(Bs**2, 1)
    out = np.empty((len(As), len(Bs)))
    for s in range(0, len(As), _BLOCK_ROWS):
        # -d^2 / 2 in place: one BLAS product per block, no full-size temporaries
        blk = out[s : s + _BLOCK_ROWS]
        np.matmul(As[s : s + _BLOCK_ROWS], Bs.T, out=blk)
        blk -= half_a[s : s + _BLOCK_ROWS, None]
        blk -= half_b
        np.minimum(blk, 0.0, out=blk)
        if kind == "se":
            np.exp(blk, out=blk)
            blk *= signal_var
            continue
        np.multiply(blk, -2.0, out=blk)
        np.sqrt(blk, out=blk)  # r
        blk *= np.sqrt(3.0) if kind == "matern32" else np.sqrt(5.0)  # s
        e = np.exp(-blk)
        if kind == "matern32":
            blk += 1.0
        else:
            blk += blk * blk / 3 + 1.0
        blk *= e
        blk *= signal_var
    return out


def _matern_r(X: np.ndarray, ls: np.ndarray) -> np.ndarray:
    """Pairwise scaled distances ``(N, N)`` of the rows of ``X``."""
    Xs = X / ls
    sq = np.sum(Xs**2, 1)
    return np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2.0 * Xs @ Xs.T, 0.0))


def _chol_with_jitter(K: np.ndarray, jitter: float) -> tuple[np.ndarray, float]:
    """Cholesky of ``K + j I``, escalating ``j`` by 10x (from ``jitter``) until it succeeds."""
    n = len(K)
    j = 0.0
    scale = max(float(np.mean(np.diag(K))), 1e-300)
    for _ in range(12):
        # LAPACK potrf on the transposed (Fortran-ordered) view of the symmetric matrix: no
        # copy, and a Fortran-ordered factor that potri/potrs then use without copying either
        A = np.asfortranarray(K + j * np.eye(n)) if j else K.T
        L, info = lapack.dpotrf(A, lower=1, clean=1, overwrite_a=bool(j))
        if info == 0:
            return L, j
        j = jitter * scale if j == 0.0 else j * 10
    raise np.linalg.LinAlgError(f"kernel matrix not positive definite even with jitter {j:.3g}")


# K^-1 for the likelihood gradient goes through float32 when the factor's condition number
# allows it: half the time of float64 potri (n = 2000: 48 vs 111 ms), and the gradient's trace
# terms stayed within 1e-6 (relative) of float64 up to cond 2e6 (tests/learn/test_gp.py)
_FLOAT32_MAX_COND = 1e8
_FLOAT32_MIN_N = 256


def _inverse_upper(L: np.ndarray, Kf: np.ndarray, noise: np.ndarray) -> np.ndarray | None:
    """``K^-1`` as a C-ordered upper triangle (the lower one zero) from the lower Cholesky
    factor ``L`` (Fortran order; overwritten in float64 mode) of ``K = Kf + diag(noise)``
    (``Kf`` has no negative entries); float32 when ``n`` is large and ``K`` well enough
    conditioned. None on failure."""
    n = len(L)
    if n >= _FLOAT32_MIN_N:
        norm1 = float(np.max(Kf.sum(axis=0) + noise))  # only here: a full pass over K
        rcond, info = lapack.dpocon(L, norm1, uplo="L")
        if info == 0 and rcond * _FLOAT32_MAX_COND > 1.0:
            # potri on the float32 copy of the float64 factor (not a float32 factorisation)
            Kl, info = lapack.spotri(L.astype(np.float32, order="F"), lower=1, overwrite_c=1)
            return Kl.T if info == 0 else None
    # LAPACK potri: a third of the work of solving for I, in place of the factor.
    # potrf(clean=1) zeroed the upper triangle and potri leaves it so; the transposed view is
    # C-ordered and upper triangular.
    Kl, info = lapack.dpotri(L, lower=1, overwrite_c=1)
    return Kl.T if info == 0 else None


@dataclass
class _Data:
    X: np.ndarray
    y: np.ndarray
    noise: np.ndarray | None  # per-point variances (heteroscedastic) or None


_MAX_ABS = 1e150  # beyond it squares and variances of the data overflow float64


def _check_xy(X: object, y: object | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    Xa = as_array(X, "X")
    if Xa.ndim == 1:
        Xa = Xa[:, None]
    if Xa.ndim != 2 or len(Xa) == 0:
        raise InvalidInputError(f"X: expected a non-empty (N, D) array, got shape {Xa.shape}")
    xbig = float(np.max(np.abs(Xa)))
    if xbig > _MAX_ABS:  # reliability D30: X x 1e300 overflowed the distances
        raise InvalidInputError(
            f"X: values up to {xbig:.3g} overflow the GP's squared distances (limit {_MAX_ABS:g}); rescale the inputs"
        )
    if y is None:
        return Xa, None
    ya = as_array(np.ravel(as_array(y, "y")), "y")
    if len(ya) != len(Xa):
        raise InvalidInputError(f"y: expected {len(Xa)} targets like X, got {len(ya)}")
    big = float(np.max(np.abs(ya)))
    if big > _MAX_ABS:  # reliability D16: y x 1e300 predicted NaN with status ok
        raise InvalidInputError(
            f"y: values up to {big:.3g} overflow the GP's squares (limit {_MAX_ABS:g}); rescale the targets"
        )
    return Xa, ya


class GaussianProcessRegressor:
    """Exact GP. Hyperparameters: ``length_scale`` (scalar or per-dimension, ARD),
    ``signal_var``, ``noise_var``; optimised in log space when ``optimize``. With per-point
    ``noise`` passed to :meth:`fit` (heteroscedastic GP) the noise variances are those values
    times a learnt global factor (``noise_var``)."""

    def __init__(
        self,
        kernel: str = "se",
        length_scale: float | np.ndarray = 1.0,
        signal_var: float = 1.0,
        noise_var: float = 0.1,
        optimize: bool = True,
        n_restarts: int = 2,
        max_iter: int = 200,
        normalize_y: bool = True,
        jitter: float = 1e-10,
        seed: int = 0,
        max_points: int = 20_000,
    ) -> None:
        self.kernel = kernel
        self.length_scale = length_scale
        self.signal_var = signal_var
        self.noise_var = noise_var
        self.optimize = optimize
        self.n_restarts = n_restarts
        self.max_iter = max_iter
        self.normalize_y = normalize_y
        self.jitter = jitter
        self.seed = seed
        #: an exact GP holds several N x N matrices: 2 x 10^4 points took 21 s and > 6 GB, 10^6
        #: failed inside numpy; more points than this raise (use SparseGPRegressor, or raise the cap)
        self.max_points = max_points

    # scikit-learn plumbing
    def get_params(self, deep: bool = True) -> dict[str, object]:
        return {
            k: getattr(self, k)
            for k in (
                "kernel",
                "length_scale",
                "signal_var",
                "noise_var",
                "optimize",
                "n_restarts",
                "max_iter",
                "normalize_y",
                "jitter",
                "seed",
                "max_points",
            )
        }

    def set_params(self, **params: object) -> GaussianProcessRegressor:
        for k, v in params.items():
            setattr(self, k, v)
        return self

    # -------------------------------------------------------------------------------------
    def _theta0(self, d: int) -> np.ndarray:
        ls_in = np.asarray(self.length_scale, dtype=np.float64)
        if ls_in.ndim > 1 or (ls_in.ndim == 1 and len(ls_in) not in (1, d)):
            # reliability D30: a wrong ARD length was a numpy broadcast ValueError
            raise InvalidInputError(
                f"length_scale: expected a scalar or {d} values (one per input dimension), got shape {ls_in.shape}"
            )
        ls = np.broadcast_to(ls_in, (d,)) if ls_in.ndim else np.full(d, float(ls_in))
        hyper = np.concatenate([ls, [float(self.signal_var), float(self.noise_var)]])
        if not np.all(np.isfinite(hyper)) or np.any(hyper <= 0):
            raise InvalidInputError(
                f"length_scale, signal_var and noise_var must be finite and positive, got {ls.tolist()}, {self.signal_var}, {self.noise_var}"
            )
        return np.log(np.concatenate([ls, [self.signal_var, self.noise_var]]))

    def _nll(self, theta: np.ndarray, data: _Data, grad: bool = True) -> tuple[float, np.ndarray]:
        """Negative LML and its gradient at ``theta`` = log (length scales, signal, noise)."""
        f, g, _ = self._likelihood(theta, data, grad, profile=False)
        return f, g

    def _nll_profiled(
        self, phi: np.ndarray, data: _Data, s2_seen: dict
    ) -> tuple[float, np.ndarray]:
        """Negative LML with the signal variance at its closed-form optimum (profiled out), and
        its gradient, at ``phi`` = log (length scales, noise / signal). Fewer L-BFGS steps than
        the full parametrisation (15 vs 20 on 1000 points, 13 with the stopping rule; same
        optimum to 1e-4 nats): the overall scale no longer couples with the other directions.
        ``s2_seen`` collects the optimal signal variance per ``phi``."""
        d = data.X.shape[1]
        theta = np.r_[phi[:d], 0.0, phi[d]]
        f, g, s2 = self._likelihood(theta, data, True, profile=True)
        s2_seen[phi.tobytes()] = s2
        return f, np.r_[g[:d], g[d + 1]]

    def _likelihood(
        self, theta: np.ndarray, data: _Data, grad: bool, profile: bool
    ) -> tuple[float, np.ndarray, float]:
        """(negative LML, its gradient, signal-variance factor). With ``profile`` the kernel of
        ``theta`` (unit signal variance expected) is scaled by ``s2 = y^T K^-1 y / n`` (within
        the bounds), the maximiser over the common scale of signal and noise; the gradient is then
        that of the scaled model (zero along that scale wherever ``s2`` is not clipped)."""
        X, y = data.X, data.y
        n, d = X.shape
        ls, sf, sn = np.exp(theta[:d]), np.exp(theta[d]), np.exp(theta[d + 1])
        Kf = kernel_matrix(self.kernel, X, X, ls, sf)
        noise = sn * (data.noise if data.noise is not None else np.ones(n))
        # the noise goes onto Kf's diagonal for the factorisation (which copies) and comes off
        # again afterwards: one n x n array fewer than factorising a copy
        kdiag = Kf.diagonal().copy()
        Kf.flat[:: n + 1] += noise
        fail = 1e25, np.zeros_like(theta), 1.0
        try:
            L, _ = _chol_with_jitter(Kf, self.jitter)
        except np.linalg.LinAlgError:
            return fail
        finally:
            Kf.flat[:: n + 1] = kdiag
        alpha, _ = lapack.dpotrs(L, y[:, None], lower=1)
        alpha = alpha[:, 0]
        logdet = np.sum(np.log(np.diag(L)))
        q = float(y @ alpha)
        s2 = 1.0
        if profile:
            s2 = float(np.clip(q / n, *np.exp(_LOG_BOUNDS)))
            # the scaled model's K^-1 and alpha alpha^T, relative to the unscaled kernel's
            # derivatives: alpha / sqrt(s2) in the gradient below (see _nll_profiled)
            alpha /= np.sqrt(s2)
            logdet += 0.5 * n * np.log(s2)
        nll = 0.5 * q / s2 + logdet + 0.5 * n * np.log(2 * np.pi)
        if not grad:
            return float(nll), np.zeros_like(theta), s2
        U = _inverse_upper(L, Kf, noise)
        if U is None:
            return fail
        g = np.zeros_like(theta)
        # dK/dtheta = M * (pairwise squared scaled distance terms), with M = Kf for SE
        if self.kernel == "se":
            M = Kf
        else:
            r = _matern_r(X, ls)
            if self.kernel == "matern32":
                M = sf * 3.0 * np.exp(-np.sqrt(3.0) * r)
            else:
                M = sf * (5.0 / 3.0) * (1 + np.sqrt(5.0) * r) * np.exp(-np.sqrt(5.0) * r)
        # W = alpha alpha^T - K^-1 is never formed: the alpha part is matrix-vector products, the
        # K^-1 part uses the triangle G = U * M and its transpose (no n x n mirroring). U may be
        # float32 (see _inverse_upper); its reductions accumulate in float64.
        kinv_diag = U.diagonal().astype(np.float64)
        kinv_kf = None if M is Kf else 2.0 * float(np.vdot(U, Kf)) - float(kinv_diag @ kdiag)
        G = U
        G *= M
        gd = G.diagonal().astype(np.float64)
        if kinv_kf is None:  # SE: sum(U * Kf) is sum(G)
            kinv_kf = 2.0 * float(G.sum(dtype=np.float64)) - float(gd.sum())
        # sum_ij F_ij (x_ik - x_jk)^2 = 2 sum_i x_ik^2 (F 1)_i - 2 x_k^T F x_k for symmetric F:
        # matrix products instead of d n x n temporaries (X is centred, so no cancellation)
        Xc = X - X.mean(axis=0)
        Xg = Xc.astype(G.dtype)
        aX = alpha[:, None] * Xc
        FX = alpha[:, None] * (M @ aX) - (G @ Xg + G.T @ Xg - gd[:, None] * Xc)
        Ma = M @ alpha
        rowsum = G.sum(axis=1, dtype=np.float64) + G.sum(axis=0, dtype=np.float64)
        rs = alpha * Ma - (rowsum - gd)
        g[:d] = -(rs @ Xc**2 - np.einsum("ik,ik->k", Xc, FX)) / ls**2
        aKa = float(alpha @ Ma) if self.kernel == "se" else float(alpha @ (Kf @ alpha))
        g[d] = -0.5 * (aKa - kinv_kf)
        g[d + 1] = -0.5 * float(np.sum((alpha**2 - kinv_diag) * noise))
        return float(nll), g, s2

    def log_marginal_likelihood(
        self, theta: np.ndarray | None = None, eval_gradient: bool = False
    ) -> float | tuple[float, np.ndarray]:
        """Log marginal likelihood at ``theta`` (log hyperparameters: length scales, signal and
        noise variance; default: the fitted ones), with its gradient when ``eval_gradient``
        (scikit-learn's signature)."""
        if not hasattr(self, "theta_"):
            raise InvalidInputError("log_marginal_likelihood: call fit first")
        t = self.theta_ if theta is None else np.asarray(theta, dtype=np.float64)
        nll, g = self._nll(t, self._data, grad=eval_gradient)
        return (-nll, -g) if eval_gradient else -nll

    def fit(self, X: object, y: object, noise: object | None = None) -> GaussianProcessRegressor:
        """Fit to ``X (N, D)``, ``y (N,)``; optional per-point noise variances ``noise (N,)``
        (relative to ``noise_var``, which is then learnt as a global factor)."""
        Xa, ya = _check_xy(X, y)
        if ya is None:
            raise InvalidInputError("y: expected an array of targets, got None")
        if len(Xa) > self.max_points:  # reliability: input caps
            gb = 3 * 8 * len(Xa) ** 2 / 1e9
            raise InvalidInputError(
                f"X: {len(Xa)} points exceed max_points={self.max_points} of the exact GP (~{gb:.0f} GB); use SparseGPRegressor or pass max_points"
            )
        nz = None
        if noise is not None:
            nz = as_array(np.ravel(noise), "noise", shape=(len(Xa),))
            if np.any(nz <= 0):
                raise InvalidInputError("noise: per-point variances must be > 0")
        self.y_mean_ = float(ya.mean()) if self.normalize_y else 0.0
        self.y_std_ = float(ya.std()) if self.normalize_y and ya.std() > 0 else 1.0
        yn = (ya - self.y_mean_) / self.y_std_
        self._data = _Data(Xa, yn, None if nz is None else nz / self.y_std_**2)
        theta = self._theta0(Xa.shape[1])
        if self.optimize and len(Xa) > 1:
            rng = make_rng(self.seed)
            starts = [theta] + [
                rng.uniform(-2.0, 2.0, len(theta))
                + np.r_[np.log(np.std(Xa, 0) + 1e-12), 0.0, np.log(0.1)]
                for _ in range(self.n_restarts)
            ]
            best = None
            s2_seen: dict[bytes, float] = {}
            d = Xa.shape[1]
            # one thread for small problems; for large ones as many as there are idle cores
            # (threads sharing a core with other work halve the speed: core/threads.py)
            small = len(Xa) < _SINGLE_THREAD_BELOW
            with threadpool_limits(1 if small else blas_threads_for_idle(), "blas"):
                for t0 in starts:
                    t0 = np.clip(t0, *_LOG_BOUNDS)
                    res = minimize(
                        self._nll_profiled,
                        np.r_[t0[:d], np.clip(t0[d + 1] - t0[d], *_LOG_BOUNDS)],
                        args=(self._data, s2_seen),
                        jac=True,
                        method="L-BFGS-B",
                        bounds=[_LOG_BOUNDS] * (d + 1),
                        # stop once a step gains less than ~1e-3 nats (|LML| is O(n)): the
                        # default 2e-9 relative spent 3-5 of ~20 evaluations on < 1e-4 nats
                        options={"maxiter": self.max_iter, "ftol": _FTOL_NATS / len(Xa)},
                    )
                    if best is None or res.fun < best.fun:
                        best = res
            phi = best.x
            s2 = s2_seen.get(phi.tobytes())
            if s2 is None:  # L-BFGS returns a point it evaluated; recomputed to be safe
                s2 = self._likelihood(np.r_[phi[:d], 0.0, phi[d]], self._data, False, True)[2]
            theta = np.r_[phi[:d], np.log(s2), phi[d] + np.log(s2)]
            self.optimizer_status_ = str(best.message)
        self.theta_ = theta
        d = Xa.shape[1]
        self.length_scale_ = np.exp(theta[:d])
        self.signal_var_ = float(np.exp(theta[d])) * self.y_std_**2
        self.noise_var_ = float(np.exp(theta[d + 1])) * (1.0 if nz is not None else self.y_std_**2)
        self._factor()
        return self

    def _factor(self) -> None:
        X, y = self._data.X, self._data.y
        d = X.shape[1]
        ls, sf, sn = np.exp(self.theta_[:d]), np.exp(self.theta_[d]), np.exp(self.theta_[d + 1])
        noise = sn * (self._data.noise if self._data.noise is not None else np.ones(len(X)))
        K = kernel_matrix(self.kernel, X, X, ls, sf) + np.diag(noise)
        try:
            self.L_, self.jitter_ = _chol_with_jitter(K, self.jitter)
        except np.linalg.LinAlgError as exc:
            raise InvalidInputError(f"GP fit failed: {exc}") from None
        # a Status: ok, or repaired_covariance when jitter had to be added (status_message_ says how much)
        self.status_ = Status.OK if self.jitter_ == 0 else Status.REPAIRED_COVARIANCE
        self.status_message_ = (
            "ok" if self.jitter_ == 0 else f"jitter {self.jitter_:.3g} added to the kernel diagonal"
        )
        self.alpha_ = cho_solve((self.L_, True), y)
        self.X_train_ = X

    def predict(
        self, X: object, return_std: bool = False, return_var: bool = False, batch: int = 4096
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Predictive mean ``(M,)`` and, on request, the standard deviation or variance of the
        latent function (add ``noise_var_`` for noisy observations). Works in batches."""
        if not hasattr(self, "alpha_"):
            raise InvalidInputError("predict: call fit first")
        Xs, _ = _check_xy(X)
        if Xs.shape[1] != self.X_train_.shape[1]:
            raise InvalidInputError(
                f"X: expected {self.X_train_.shape[1]} features, got {Xs.shape[1]}"
            )
        d = Xs.shape[1]
        ls, sf = np.exp(self.theta_[:d]), np.exp(self.theta_[d])
        mean = np.empty(len(Xs))
        var = np.empty(len(Xs))
        for s in range(0, len(Xs), batch):
            Ks = kernel_matrix(self.kernel, Xs[s : s + batch], self.X_train_, ls, sf)
            mean[s : s + batch] = Ks @ self.alpha_
            if return_std or return_var:
                v = solve_triangular(self.L_, Ks.T, lower=True)
                var[s : s + batch] = np.maximum(sf - np.sum(v * v, 0), 0.0)
        mean = mean * self.y_std_ + self.y_mean_
        if return_var:
            return mean, var * self.y_std_**2
        if return_std:
            return mean, np.sqrt(var) * self.y_std_
        return mean


class SparseGPRegressor:
    """Sparse GP with ``n_inducing`` inducing inputs (k-means++-style farthest-point subset):
    ``method="vfe"`` (Titsias) or ``"fitc"`` predictive equations. Hyperparameters are learnt by an
    exact GP on a random subset of ``hyper_subset`` points, then the full data enter through the
    inducing points in O(n m²) time and O(n m) memory (processed in chunks)."""

    def __init__(
        self,
        kernel: str = "se",
        n_inducing: int = 256,
        method: str = "vfe",
        hyper_subset: int = 1000,
        seed: int = 0,
        chunk: int = 20000,
    ) -> None:
        self.kernel, self.n_inducing, self.method, self.hyper_subset, self.seed, self.chunk = (
            kernel,
            n_inducing,
            method,
            hyper_subset,
            seed,
            chunk,
        )

    def fit(self, X: object, y: object) -> SparseGPRegressor:
        if self.method not in ("vfe", "fitc"):
            raise InvalidInputError(f"method: expected 'vfe' or 'fitc', got {self.method!r}")
        Xa, ya = _check_xy(X, y)
        if ya is None:
            raise InvalidInputError("y: expected an array of targets, got None")
        rng = make_rng(self.seed)
        sub = rng.choice(len(Xa), size=min(self.hyper_subset, len(Xa)), replace=False)
        exact = GaussianProcessRegressor(
            self.kernel, length_scale=np.std(Xa, 0) + 1e-6, n_restarts=1, seed=self.seed
        ).fit(Xa[sub], ya[sub])
        self.hyper_ = exact
        d = Xa.shape[1]
        ls, sf = exact.length_scale_, exact.signal_var_ / exact.y_std_**2
        sn = exact.noise_var_ / exact.y_std_**2
        yn = (ya - exact.y_mean_) / exact.y_std_
        m = min(self.n_inducing, len(Xa))
        # farthest-point selection on a random pool: spread-out inducing inputs
        pool = Xa[rng.choice(len(Xa), size=min(len(Xa), 20 * m), replace=False)] / ls
        idx = [0]
        dmin = np.sum((pool - pool[0]) ** 2, 1)
        for _ in range(m - 1):
            j = int(np.argmax(dmin))
            idx.append(j)
            dmin = np.minimum(dmin, np.sum((pool - pool[j]) ** 2, 1))
        Z = pool[idx] * ls
        Kuu = kernel_matrix(self.kernel, Z, Z, ls, sf)
        Lu, _ = _chol_with_jitter(Kuu, 1e-8)
        A = np.zeros((m, m))
        b = np.zeros(m)
        for s in range(0, len(Xa), self.chunk):
            Kuf = kernel_matrix(self.kernel, Z, Xa[s : s + self.chunk], ls, sf)
            if self.method == "fitc":
                V = solve_triangular(Lu, Kuf, lower=True)
                lam = np.maximum(sf - np.sum(V * V, 0), 0.0) + sn
            else:
                lam = np.full(Kuf.shape[1], sn)
            A += (Kuf / lam) @ Kuf.T
            b += Kuf @ (yn[s : s + self.chunk] / lam)
        Sigma = Kuu + A
        Ls, self.jitter_ = _chol_with_jitter(0.5 * (Sigma + Sigma.T), 1e-8)
        self.Z_, self.Lu_, self.Ls_ = Z, Lu, Ls
        self.w_ = cho_solve((Ls, True), b)
        self._params = (ls, sf, sn, exact.y_mean_, exact.y_std_)
        self.status_ = Status.OK if self.jitter_ == 0 else Status.REPAIRED_COVARIANCE
        self.status_message_ = "ok" if self.jitter_ == 0 else f"jitter {self.jitter_:.3g}"
        _ = d
        return self

    def predict(
        self, X: object, return_std: bool = False, batch: int = 20000
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        if not hasattr(self, "w_"):
            raise InvalidInputError("predict: call fit first")
        Xs, _ = _check_xy(X)
        ls, sf, _sn, ym, ys = self._params
        mean = np.empty(len(Xs))
        var = np.empty(len(Xs))
        for s in range(0, len(Xs), batch):
            Ksu = kernel_matrix(self.kernel, Xs[s : s + batch], self.Z_, ls, sf)
            mean[s : s + batch] = Ksu @ self.w_
            if return_std:
                a = solve_triangular(self.Lu_, Ksu.T, lower=True)
                c = solve_triangular(self.Ls_, Ksu.T, lower=True)
                var[s : s + batch] = np.maximum(sf - np.sum(a * a, 0) + np.sum(c * c, 0), 0.0)
        mean = mean * ys + ym
        return (mean, np.sqrt(var) * ys) if return_std else mean
