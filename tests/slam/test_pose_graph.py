"""Pose-graph optimisation: Jacobians, the stored Intel and M3500 graphs, covariances."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.io.posegraph import PoseGraph, read_pose_graph
from robopercept.slam.pose_graph import (
    edge_errors,
    initialize_lago,
    marginal_covariances,
    optimize_pose_graph,
)


def test_jacobians_match_finite_differences() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(0, 2, (8, 3))
    edges = np.array([[0, 1], [2, 3], [4, 5], [6, 7]])
    z = rng.normal(0, 1, (4, 3))
    e, ji, jj = edge_errors(x, edges, z)
    h = 1e-7
    for which, jac in ((0, ji), (1, jj)):
        for k in range(3):
            xp = x.copy()
            xp[edges[:, which], k] += h
            num = (edge_errors(xp, edges, z)[0] - e) / h
            np.testing.assert_allclose(num, jac[:, :, k], atol=1e-5)


@pytest.mark.parametrize(
    ("name", "best"),
    [("input_INTEL_g2o.g2o", 215.830235), ("M3500_P_toro.graph", 3534.733582)],
)
def test_stored_graphs_reach_the_optimum(name: str, best: float) -> None:
    g = read_pose_graph(need_dataset("laser_logs") / "pose_graphs" / name)
    # best value reached here by any solver: ours from odometry and from LAGO; scipy's
    # least_squares (trf, sparse Jacobian, 200 evaluations) stops higher (218.05 / 3535.56)
    for init in (None, initialize_lago(g)):
        r = optimize_pose_graph(g, initial=init)
        assert r.status == "ok" and r.iterations <= 15
        assert r.chi2 <= best * 1.001
        assert r.chi2 < r.chi2_initial


def test_marginal_covariances_match_a_chain() -> None:
    # a chain of 4 nodes with unit-variance odometry: covariance grows like the sum of steps
    n = 4
    edges = np.array([[i, i + 1] for i in range(n - 1)])
    z = np.tile([1.0, 0.0, 0.0], (n - 1, 1))
    info = np.tile(np.diag([100.0, 100.0, 400.0]), (n - 1, 1, 1))
    g = PoseGraph(np.arange(n), np.zeros((n, 3)), edges, z, info, np.arange(n) == 0)
    r = optimize_pose_graph(g)
    np.testing.assert_allclose(r.poses[:, 0], [0, 1, 2, 3], atol=1e-9)
    cov = marginal_covariances(g, r.poses)
    assert np.all(cov[0] == 0)
    np.testing.assert_allclose(cov[1:, 2, 2], [0.0025 * k for k in (1, 2, 3)], rtol=1e-9)
    # lateral variance of the last node: sum over steps of var_y + var_theta * lever^2
    assert cov[3, 1, 1] == pytest.approx(3 * 0.01 + 0.0025 * (1 + 4), rel=1e-9)


def _gtsam_optimize(g: PoseGraph, x0: np.ndarray):
    """gtsam's LM on ``g`` from ``x0``: poses, its own 2 x error, iterations."""
    pytest.importorskip("gtsam")  # the dev extra installs it: a peer, not a dependency
    from robopercept.testing.peers import run_gtsam_lm

    return run_gtsam_lm(g, x0)[:3]


def _chi2(g: PoseGraph, x: np.ndarray) -> float:
    e, _, _ = edge_errors(x, g.edges, g.measurements)
    return float(np.einsum("ni,nij,nj->", e, g.information, e))


def test_m3500_agrees_with_gtsam() -> None:
    g = read_pose_graph(need_dataset("laser_logs") / "pose_graphs" / "M3500_P_toro.graph")
    ours = optimize_pose_graph(g)
    x, own, _ = _gtsam_optimize(g, g.poses)
    # gtsam's error is the Lie-algebra log of the edge residual, ours g2o's (translation in the
    # measurement's frame): each solver reaches the lower value of its own cost (gtsam 3534.76
    # in its terms, ours 3534.73 in ours; gtsam's poses score 3735.9 in ours) and the two
    # optima lie within 6 mm / 1e-4 rad of each other (measured 4.8 mm, 5.4 mm)
    assert own == pytest.approx(3534.76, rel=1e-4)
    assert ours.chi2 <= _chi2(g, x)
    d = x - ours.poses
    d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d[:, :2]).max() < 0.01 and np.abs(d[:, 2]).max() < 0.01


def test_intel_g2o_ours_at_least_as_low_as_gtsam() -> None:
    g = read_pose_graph(need_dataset("laser_logs") / "pose_graphs" / "input_INTEL_g2o.g2o")
    ours = optimize_pose_graph(g).chi2
    # measured with gtsam 4.3.0: its LM cannot decrease its cost from either start (0
    # iterations; the stored information reaches 2.7e12 on pure-rotation edges, near-singular
    # translation blocks written for g2o's error); ours reaches 215.83 from both
    for x0 in (g.poses, initialize_lago(g)):
        x, _, _ = _gtsam_optimize(g, x0)
        assert ours <= _chi2(g, x) * 1.001
