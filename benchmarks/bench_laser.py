"""Laser mapping and SLAM speed: pose-graph solve (ours vs scipy's least_squares and gtsam's
Levenberg-Marquardt on the stored graphs), per-scan matching time (correlative + Gauss-Newton, point-to-line ICP),
occupancy integration per scan, one MCL sensor update with 5,000 particles (likelihood field
and beam model, vectorised, vs a per-particle loop), and — with ``--full`` — whole-log graph
SLAM, RBPF and scan matching on the raw Intel and fr079 logs against their duration (target
>= 5x real time), with the relation errors."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares

from robopercept.eval.relations import relation_errors
from robopercept.io.carmen import read_carmen
from robopercept.io.posegraph import read_pose_graph
from robopercept.io.relations import read_relations
from robopercept.mapping.occupancy import occupancy_grid
from robopercept.slam.grid_mcl import BeamModel, LikelihoodFieldModel
from robopercept.slam.laser_slam import laser_slam, scan_points_local
from robopercept.slam.pose_graph import edge_errors, initialize_lago, optimize_pose_graph
from robopercept.slam.rbpf import rbpf_slam
from robopercept.slam.scan_matching import (
    LikelihoodField,
    correlative_match,
    icp_point_to_line,
    transform_points,
)
from robopercept.testing.peers import run_gtsam_lm

DATA = (
    Path(
        os.environ.get("ROBOPERCEPT_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
    )
    / "laser_logs"
)


def bench_pose_graphs() -> None:
    for name in ("input_INTEL_g2o.g2o", "M3500_P_toro.graph"):
        g = read_pose_graph(DATA / "pose_graphs" / name)
        x0 = initialize_lago(g)
        t = time.perf_counter()
        r = optimize_pose_graph(g, initial=x0)
        ours = time.perf_counter() - t
        free = ~g.fixed
        chol = np.linalg.cholesky(g.information)
        pos = np.cumsum(free) - 1
        rows, cols = [], []
        for k, (a, b) in enumerate(g.edges):
            for nd in (a, b):
                if free[nd]:
                    for i in range(3):
                        rows += [3 * k + i] * 3
                        cols += [3 * pos[nd] + j for j in range(3)]
        pattern = sp.csr_matrix(
            (np.ones(len(rows)), (rows, cols)), shape=(3 * len(g.edges), 3 * int(free.sum()))
        )

        def res(z: np.ndarray, x0=x0, free=free, g=g, chol=chol) -> np.ndarray:
            x = x0.copy()
            x[free] = z.reshape(-1, 3)
            e, _, _ = edge_errors(x, g.edges, g.measurements)
            return np.einsum("nji,nj->ni", chol, e).ravel()

        t = time.perf_counter()
        s = least_squares(
            res, x0[free].ravel(), jac_sparsity=pattern, method="trf", x_scale="jac", max_nfev=200
        )
        peer = time.perf_counter() - t
        print(
            f"{name:22s} ours chi2 {r.chi2:12.4f} in {ours:6.2f} s ({r.iterations} it) | scipy least_squares chi2 {2 * s.cost:12.4f} in {peer:6.1f} s | {peer / ours:5.0f}x"
        )
        gt = _gtsam_lm(g, x0)
        if gt is not None:
            x, own, its, secs = gt
            e, _, _ = edge_errors(x, g.edges, g.measurements)
            ours_metric = float(np.einsum("ni,nij,nj->", e, g.information, e))
            print(
                f"{'':22s} gtsam LM from LAGO: own cost {own:12.4f} (ours {ours_metric:.4f}) in {secs:6.2f} s ({its} it) | {secs / ours:5.1f}x"
            )


def _gtsam_lm(g, x0: np.ndarray):
    """gtsam's Levenberg-Marquardt (the field's reference solver), or None without gtsam."""
    try:
        return run_gtsam_lm(g, x0)
    except ImportError:
        print("  (gtsam not installed: pip install gtsam for the peer)")
        return None


def bench_matching() -> None:
    log = read_carmen(DATA / "intel-corrected.log.gz")
    p = log.laser_poses
    tc, ti, n = 0.0, 0.0, 100
    for i in range(1, n + 1):
        ref = transform_points(
            p[i - 1], scan_points_local(log.ranges[i - 1], log.angles, log.max_range)
        )
        cur = scan_points_local(log.ranges[i], log.angles, log.max_range)
        f = LikelihoodField(ref, resolution=0.05, sigma=0.05)
        t = time.perf_counter()
        correlative_match(f, cur, p[i] + 0.05, window_xy=0.3, window_theta=0.25)
        tc += time.perf_counter() - t
        t = time.perf_counter()
        icp_point_to_line(ref, cur, p[i] + 0.05)
        ti += time.perf_counter() - t
    print(
        f"scan matching, 180 beams: correlative+GN {1e3 * tc / n:.1f} ms, point-to-line ICP {1e3 * ti / n:.1f} ms per scan"
    )
    t = time.perf_counter()
    occupancy_grid(log.laser_poses, log.ranges, log.angles, max_range=log.max_range)
    print(
        f"occupancy integration: {1e3 * (time.perf_counter() - t) / len(log):.2f} ms per 180-beam scan (5 cm cells, 20 m clearing)"
    )


def bench_mcl() -> None:
    log = read_carmen(DATA / "intel-corrected.log.gz")
    grid = occupancy_grid(log.laser_poses, log.ranges, log.angles, max_range=log.max_range)
    rng = np.random.default_rng(0)
    sel = np.linspace(0, log.ranges.shape[1] - 1, 30).astype(int)
    r, a = log.ranges[100, sel].astype(float), log.angles[sel]
    for name, model in (
        ("likelihood field", LikelihoodFieldModel(grid, max_range=30.0)),
        ("beam (ray cast)", BeamModel(grid, max_range=30.0)),
    ):
        states = model.uniform(5000, rng)
        t = time.perf_counter()
        for _ in range(5):
            model.loglik(states, r, a)
        ours = (time.perf_counter() - t) / 5
        t = time.perf_counter()
        for s_ in states[:200]:  # the per-particle loop a course script writes
            model.loglik(s_[None], r, a)
        loop = (time.perf_counter() - t) / 200 * 5000
        print(
            f"MCL update, 5000 particles x 30 beams, {name:16s}: {1e3 * ours:7.1f} ms | "
            f"per-particle loop {1e3 * loop:8.0f} ms | {loop / ours:5.0f}x"
        )


def bench_full() -> None:
    for name in ("intel", "freiburg-079"):
        raw = read_carmen(DATA / f"{name}-raw.log.gz")
        rel = read_relations(DATA / f"{name}.relations")
        for method in ("graph", "rbpf", "scan-matching"):
            r = rbpf_slam(raw) if method == "rbpf" else laser_slam(raw, method=method)
            s = relation_errors(r.stamps, r.poses, rel).summary()
            span = float(np.ptp(raw.stamps))
            print(
                f"{name:13s} {method:13s} {s['trans_mean_m']:.4f} +- {s['trans_std_m']:.4f} m, "
                f"{s['rot_mean_deg']:.3f} +- {s['rot_std_deg']:.3f} deg ({s['relations_scored']} relations); "
                f"{r.seconds:.0f} s for {span:.0f} s of log ({span / r.seconds:.1f}x real time), {r.loop_closures} loops"
            )


if __name__ == "__main__":
    bench_pose_graphs()
    bench_matching()
    bench_mcl()
    if "--full" in sys.argv:
        bench_full()
