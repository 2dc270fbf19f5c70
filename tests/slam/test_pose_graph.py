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
