"""SLAM and filter speed: FastSLAM 1.0/2.0 per step over particles x landmarks, KF/EKF/UKF
predict+update per step against FilterPy on the same models, MCL per step, batch least-squares
SLAM against scipy.optimize.least_squares on the same residuals.
Usage: python benchmarks/bench_slam.py"""

from __future__ import annotations

import time

import numpy as np

from robopercept.filters import (
    KalmanFilter,
    MerweSigmaPoints,
    ekf_predict,
    ekf_update,
    kf_predict,
    kf_update,
    ukf_predict,
    ukf_update,
)
from robopercept.geometry.angles import wrap_angle
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.slam import (
    OdometryMotionModel,
    RangeBearingModel,
    fastslam,
    monte_carlo_localization,
)
from robopercept.types import Landmarks


def synthetic_log(n_landmarks: int, steps: int, seen_frac: float = 0.8, seed: int = 0) -> SlamLog:
    """A robot driving a circle among ``n_landmarks``; ``seen_frac`` of them sighted per step."""
    rng = np.random.default_rng(seed)
    lm = rng.uniform(-15, 15, (n_landmarks, 2))
    th = np.linspace(0, 2 * np.pi, steps)
    poses = np.column_stack([5 * np.cos(th), 5 * np.sin(th), wrap_angle(th + np.pi / 2)])
    from robopercept.io.datasets.slamlog import odometry_between

    k = max(1, int(seen_frac * n_landmarks))
    step, ids, z = [], [], []
    sensor = RangeBearingModel(0.1, 0.02)
    for t in range(steps):
        sel = rng.choice(n_landmarks, k, replace=False)
        zz = sensor.predict(np.tile(poses[t], (k, 1)), lm[sel]) + rng.normal(size=(k, 2)) * [
            0.1,
            0.02,
        ]
        step.append(np.full(k, t))
        ids.append(sel)
        z.append(zz)
    return SlamLog(
        "synthetic",
        np.arange(steps) * 0.1,
        odometry_between(poses),
        np.concatenate(step),
        np.concatenate(ids),
        np.concatenate(z),
        poses[0],
        landmarks=Landmarks(np.arange(n_landmarks), xy=lm),
    )


def bench_fastslam() -> None:
    print("FastSLAM time per step (sightings per step = 0.8 x landmarks, all initialised)")
    print(f"{'particles':>10}{'landmarks':>10}{'FS1 [ms]':>10}{'FS2 [ms]':>10}{'FS2 steps/s':>12}")
    mm, sm = OdometryMotionModel((0.01, 0.001, 0.01, 0.001)), RangeBearingModel(0.1, 0.02)
    for m in (100, 500, 1000):
        for n in (15, 50, 200):
            steps = 12 if m * n > 20000 else 40
            log = synthetic_log(n, steps)
            out = []
            for v in (1, 2):
                t = time.perf_counter()
                fastslam(
                    log,
                    version=v,
                    n_particles=m,
                    motion=mm,
                    sensor=sm,
                    init_sightings=1,
                    trajectory="filtered",
                )
                out.append((time.perf_counter() - t) / steps * 1000)
            print(f"{m:>10}{n:>10}{out[0]:>10.1f}{out[1]:>10.1f}{1000 / out[1]:>12.0f}")


def best_of(ours, peer, rounds: int = 5) -> tuple[float, float]:
    """Each side's fastest of ``rounds`` runs, the two alternating (this machine's load comes and
    goes: one run each, back to back, moved the EKF ratio between 2.9x and 4.6x)."""
    t_ours, t_peer = np.inf, np.inf
    for _ in range(rounds):
        t = time.perf_counter()
        ours()
        t_ours = min(t_ours, time.perf_counter() - t)
        t = time.perf_counter()
        peer()
        t_peer = min(t_peer, time.perf_counter() - t)
    return t_ours, t_peer


def bench_gaussian_filters(n: int = 2000) -> None:
    from filterpy.kalman import ExtendedKalmanFilter as FpEKF
    from filterpy.kalman import KalmanFilter as FpKF
    from filterpy.kalman import MerweScaledSigmaPoints
    from filterpy.kalman import UnscentedKalmanFilter as FpUKF

    rng = np.random.default_rng(0)
    F = np.eye(4)
    F[0, 2] = F[1, 3] = 0.1
    H = np.eye(2, 4)
    Q, R = np.eye(4) * 1e-3, np.eye(2) * 0.05
    zs = rng.normal(size=(n, 2))
    from robopercept.filters import compiled

    # compile (or load from numba's cache) outside the timed loops: a one-time cost per process
    t = time.perf_counter()
    warm = KalmanFilter(np.zeros(4), np.eye(4))
    warm.predict(F, Q)
    warm.update(zs[0], H, R)
    ekf_update(
        *ekf_predict(np.zeros(3), np.eye(3), np.zeros(3), np.eye(3), np.eye(3)),
        np.ones(2),
        np.zeros(2),
        np.eye(2, 3),
        np.eye(2),
    )
    kernels = (
        f"numba kernels, warm-up {time.perf_counter() - t:.2f} s"
        if compiled.AVAILABLE
        else "numpy path: numba off or not installed"
    )
    print(f"\nper predict+update, {n} steps: ours ({kernels}) vs FilterPy (same models)")
    # KF: constant velocity, 4-D state, 2-D position measurement
    ours_kf = KalmanFilter(np.zeros(4), np.eye(4))
    t = time.perf_counter()
    for z in zs:
        ours_kf.predict(F, Q)
        ours_kf.update(z, H, R)
    ours = time.perf_counter() - t
    x = ours_kf.x[None]
    kf = FpKF(4, 2)
    kf.F, kf.H, kf.Q, kf.R, kf.P = F, H, Q, R, np.eye(4)
    t = time.perf_counter()
    for z in zs:
        kf.predict()
        kf.update(z)
    peer = time.perf_counter() - t
    assert np.allclose(kf.x.ravel(), x[0], atol=1e-9)
    print(
        f"  KF   ours {ours / n * 1e6:7.1f} us  FilterPy {peer / n * 1e6:7.1f} us  ratio {peer / ours:5.2f}x"
    )
    # the tracker's case: N filters at once (batched functions) vs N FilterPy objects
    N, steps = 100, 200
    zs_b = rng.normal(size=(steps, N, 2))
    xb, Pb = np.zeros((N, 4)), np.tile(np.eye(4), (N, 1, 1))
    Qb, Rb = np.tile(Q, (N, 1, 1)), np.tile(R, (N, 1, 1))
    t = time.perf_counter()
    for z in zs_b:
        xb, Pb = kf_predict(xb, Pb, F, Qb)
        xb, Pb = kf_update(xb, Pb, z, H, Rb)[:2]
    ours = time.perf_counter() - t
    fps = []
    for _ in range(N):
        f = FpKF(4, 2)
        f.F, f.H, f.Q, f.R, f.P = F, H, Q, R, np.eye(4)
        fps.append(f)
    t = time.perf_counter()
    for z in zs_b:
        for f, zz in zip(fps, z, strict=True):
            f.predict()
            f.update(zz)
    peer = time.perf_counter() - t
    assert np.allclose(fps[7].x.ravel(), xb[7], atol=1e-9)
    print(
        f"  KF x{N} batched: ours {ours / steps * 1e6:8.1f} us  FilterPy {peer / steps * 1e6:8.1f} us"
        f" per step  ratio {peer / ours:5.2f}x"
    )
    # EKF / UKF: planar pose, range-bearing to a fixed landmark
    lm = np.array([5.0, 3.0])
    sensor = RangeBearingModel(0.1, 0.02)
    Qp, Rz = np.diag([1e-3, 1e-3, 1e-4]), sensor.R
    z_rb = sensor.predict(np.zeros((1, 3)), lm[None])[0] + rng.normal(size=(n, 2)) * [0.1, 0.02]

    def h(x: np.ndarray) -> np.ndarray:
        return sensor.predict(x[None], lm[None])[0]

    def Hj(x: np.ndarray) -> np.ndarray:
        return sensor.jacobians(x[None], lm[None])[0][0]

    def res(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return sensor.residual(a, b)

    I3 = np.eye(3)

    def ours_ekf(h, Hj) -> None:
        x, P = np.zeros(3), np.eye(3) * 0.1
        for z in z_rb:
            x, P = ekf_predict(x, P, x, I3, Qp)
            r = ekf_update(x, P, z, h(x), Hj(x), Rz, residual=res)
            x, P = r.x, r.P

    def peer_ekf(h, Hj) -> None:
        ek = FpEKF(3, 2)
        ek.x, ek.P, ek.Q, ek.R = np.zeros(3), np.eye(3) * 0.1, Qp, Rz
        for z in z_rb:
            ek.predict()
            ek.update(z, Hj, h, residual=res)

    ours, peer = best_of(lambda: ours_ekf(h, Hj), lambda: peer_ekf(h, Hj))
    print(
        f"  EKF  ours {ours / n * 1e6:7.1f} us  FilterPy {peer / n * 1e6:7.1f} us  ratio {peer / ours:5.2f}x"
    )
    # the filters' own algebra: h() and H() return precomputed arrays (above, both sides call
    # the same model functions, ~5 us of each step)
    zh0, H0 = h(np.zeros(3)), Hj(np.zeros(3))
    ours, peer = best_of(
        lambda: ours_ekf(lambda _x: zh0, lambda _x: H0),
        lambda: peer_ekf(lambda _x: zh0, lambda _x: H0),
    )
    print(
        f"  EKF algebra only (constant h, H): ours {ours / n * 1e6:7.1f} us  FilterPy"
        f" {peer / n * 1e6:7.1f} us  ratio {peer / ours:5.2f}x"
    )

    def hs(s: np.ndarray) -> np.ndarray:
        return sensor.predict(s, np.tile(lm, (len(s), 1)))

    pts = MerweSigmaPoints(3, alpha=1.0, beta=2.0, kappa=0.0)

    def ours_ukf() -> None:
        x, P = np.zeros(3), np.eye(3) * 0.1
        for z in z_rb:
            x, P = ukf_predict(x, P, lambda s: s, Qp, pts)
            r = ukf_update(x, P, z, hs, Rz, pts, residual=res)
            x, P = r.x, r.P

    def peer_ukf() -> None:
        uk = FpUKF(
            3,
            2,
            0.1,
            hx=lambda s: h(s),
            fx=lambda s, dt: s,
            points=MerweScaledSigmaPoints(3, 1.0, 2.0, 0.0),
            residual_z=res,
        )
        uk.x, uk.P, uk.Q, uk.R = np.zeros(3), np.eye(3) * 0.1, Qp, Rz
        for z in z_rb:
            uk.predict()
            uk.update(z)

    ours, peer = best_of(ours_ukf, peer_ukf)
    print(
        f"  UKF  ours {ours / n * 1e6:7.1f} us  FilterPy {peer / n * 1e6:7.1f} us  ratio {peer / ours:5.2f}x"
    )


def bench_mcl() -> None:
    log = synthetic_log(15, 200, seen_frac=0.5)
    t = time.perf_counter()
    monte_carlo_localization(
        log,
        n_particles=1000,
        motion=OdometryMotionModel((0.01, 0.001, 0.01, 0.001)),
        sensor=RangeBearingModel(0.1, 0.02),
    )
    dt = (time.perf_counter() - t) / 200
    print(f"\nMCL, 1000 particles, 7 sightings per step: {dt * 1000:.2f} ms per step")


def bench_least_squares(steps: int = 300) -> None:
    """Batch least-squares SLAM on a simulated office run: ours (LM on the sparse normal
    equations with analytic Jacobians) vs scipy.optimize.least_squares (trust region, sparse
    finite-difference Jacobian: what one writes by hand) on the same residuals, both from dead
    reckoning."""
    import tempfile

    from scipy.optimize import least_squares

    from robopercept.eval.trajectory import absolute_trajectory_error
    from robopercept.io.datasets.simulated import slamlog_from_simulated
    from robopercept.sim.run import SimConfig, simulate
    from robopercept.slam import default_models, least_squares_slam
    from robopercept.slam.smoothing import LeastSquaresProblem

    with tempfile.TemporaryDirectory() as d:
        simulate("office", d, steps=steps, seed=3, config=SimConfig(image_every=0, pinhole=False))
        log = slamlog_from_simulated(d)
    motion, sensor, _ = default_models(log)
    t = time.perf_counter()
    ours = least_squares_slam(log, motion=motion, sensor=sensor)
    t_ours = time.perf_counter() - t
    prob = LeastSquaresProblem(log, motion, sensor, np.ones(len(log.meas_id), dtype=bool))
    T, K, ms = prob.T, prob.K, prob.ms
    X0 = log.dead_reckoning().poses
    L0 = prob.initial_landmarks(X0)

    def fun(v: np.ndarray) -> np.ndarray:
        return prob.residuals(v[: 3 * T].reshape(T, 3), v[3 * T :].reshape(K, 2))[0]

    pattern = prob.sparsity()
    t = time.perf_counter()
    peer = least_squares(
        fun,
        np.concatenate([X0.ravel(), L0.ravel()]),
        jac_sparsity=pattern,
        method="trf",
        x_scale="jac",
        max_nfev=200,
    )
    t_peer = time.perf_counter() - t
    from robopercept.types import Trajectory

    a_ours = absolute_trajectory_error(ours.trajectory, log.truth, "rigid").rmse
    Xp = Trajectory(log.stamp, peer.x[: 3 * T].reshape(T, 3))
    a_peer = absolute_trajectory_error(Xp, log.truth, "rigid").rmse
    print(
        f"\nleast-squares SLAM, {T} poses, {K} landmarks, {len(ms)} sightings: ours {t_ours:.2f} s"
        f" (cost {ours.meta['cost']:.1f}, ATE {a_ours:.4f} m)  scipy least_squares {t_peer:.2f} s"
        f" (cost {peer.cost:.1f}, ATE {a_peer:.4f} m)  ratio {t_peer / t_ours:.1f}x"
    )


if __name__ == "__main__":
    bench_gaussian_filters()
    bench_mcl()
    bench_least_squares()
    bench_fastslam()
