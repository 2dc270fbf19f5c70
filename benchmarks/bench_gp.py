"""GP fit (hyperparameter optimisation) + predict, ours vs scikit-learn with the same kernel
(SE-ARD + noise) and optimiser budget (L-BFGS, 1 start, <= 100 iterations); sparse GP at 10^5.
Usage: python benchmarks/bench_gp.py [--load] [n ...]  (default 1000 2000). ``--load`` runs a
CPU-burning process beside both (a shared machine: our BLAS thread policy then uses one thread,
scikit-learn's BLAS keeps all of them)."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
import tracemalloc

import numpy as np
from sklearn.gaussian_process import GaussianProcessRegressor as SkGP
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from robopercept.learn import GaussianProcessRegressor, SparseGPRegressor


def data(n: int, d: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 2, (n, d))
    y = np.sin(X @ np.linspace(1, 0.3, d)) + 0.3 * np.cos(2 * X[:, 0]) + rng.normal(0, 0.1, n)
    return X, y


def lml_eval(n: int, d: int = 4) -> None:
    """One log-marginal-likelihood evaluation with gradient at ``n`` (a full scikit-learn fit
    takes over 10 minutes there), same kernel and hyperparameters."""
    X, y = data(n, d)
    ours = GaussianProcessRegressor(
        "se", length_scale=np.ones(d), optimize=False, normalize_y=False
    ).fit(X, y)
    kern = ConstantKernel(1.0) * RBF(np.ones(d)) + WhiteKernel(0.1)
    sk = SkGP(kern, optimizer=None, normalize_y=False).fit(X, y)
    th_sk = sk.kernel_.theta  # log: constant, length scales, noise
    th = np.r_[th_sk[1 : 1 + d], th_sk[0], th_sk[-1]]
    t = time.perf_counter()
    lo, go = ours.log_marginal_likelihood(th, eval_gradient=True)
    t_ours = time.perf_counter() - t
    t = time.perf_counter()
    ls, gs = sk.log_marginal_likelihood(th_sk, eval_gradient=True)
    t_sk = time.perf_counter() - t
    gs = np.r_[gs[1 : 1 + d], gs[0], gs[-1]]
    print(
        f"n = {n}, {d}-D: one LML + gradient: ours {t_ours:.2f} s, scikit-learn {t_sk:.2f} s,"
        f" ratio {t_sk / t_ours:.2f}x; |dLML| {abs(lo - ls):.2e}, max |d grad| {np.max(np.abs(go - gs)):.2e}"
    )


@contextlib.contextmanager
def _burner(on: bool):
    """A process spinning on one core while the block runs (``--load``)."""
    p = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if on else None
    try:
        if p is not None:
            time.sleep(0.5)
        yield
    finally:
        if p is not None:
            p.kill()
            p.wait()


def main() -> None:
    load = "--load" in sys.argv
    sizes = [int(a) for a in sys.argv[1:] if a != "--load"] or [1000, 2000]
    print("under load: a CPU-burning process beside both" if load else "idle machine")
    with _burner(load):
        _table(sizes)
    if load:
        return
    _rest()


def _table(sizes: list[int]) -> None:
    print(
        f"{'n':>6}{'D':>3}{'ours fit+pred [s]':>19}{'sklearn [s]':>13}{'ratio':>7}{'RMSE ours':>11}{'RMSE sk':>9}"
    )
    for n in sizes:
        for d in (4, 6):
            X, y = data(n, d)
            Xt, yt = data(2000, d, seed=1)
            t = time.perf_counter()
            ours = GaussianProcessRegressor(
                "se", length_scale=np.ones(d), n_restarts=0, max_iter=100
            ).fit(X, y)
            po = ours.predict(Xt)
            t_ours = time.perf_counter() - t
            t = time.perf_counter()
            kern = ConstantKernel(1.0) * RBF(np.ones(d)) + WhiteKernel(0.1)
            sk = SkGP(kern, normalize_y=True, n_restarts_optimizer=0).fit(X, y)
            ps = sk.predict(Xt)
            t_sk = time.perf_counter() - t
            rmse = lambda p, yt=yt: float(np.sqrt(np.mean((p - yt) ** 2)))  # noqa: E731
            print(
                f"{n:>6}{d:>3}{t_ours:>19.2f}{t_sk:>13.2f}{t_sk / t_ours:>7.2f}{rmse(po):>11.4f}{rmse(ps):>9.4f}"
            )


def _rest() -> None:
    lml_eval(8000)
    X, y = data(100_000, 4)
    tracemalloc.start()
    t = time.perf_counter()
    sp = SparseGPRegressor(n_inducing=256, hyper_subset=1000).fit(X, y)
    sp.predict(X[:10000], return_std=True)
    dt = time.perf_counter() - t
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    Xt, yt = data(5000, 4, seed=2)
    print(
        f"sparse VFE, n = 100000, m = 256: fit + predict 10^4 in {dt:.1f} s, peak traced memory {peak / 2**30:.2f} GiB, test RMSE {np.sqrt(np.mean((sp.predict(Xt) - yt) ** 2)):.4f}"
    )


if __name__ == "__main__":
    main()
