"""2-D pose-graph optimisation: sparse Levenberg-Marquardt on SE(2) with robust kernels.

The error of an edge ``i -> j`` with measurement ``z`` is g2o's
``e = (R_z^T (R_i^T (t_j - t_i) - t_z), wrap(theta_j - theta_i - theta_z))`` and the cost
``chi2 = sum e^T Omega e`` (before a robust kernel). Jacobian blocks are built for all edges at
once; the normal equations are sparse (3N x 3N) and solved by a sparse LU. Fixed nodes (the
first one by default) hold the gauge.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry.angles import wrap_angle
from robopercept.io.posegraph import PoseGraph

__all__ = [
    "PoseGraphResult",
    "edge_errors",
    "initialize_lago",
    "marginal_covariances",
    "optimize_pose_graph",
]


@dataclass
class PoseGraphResult:
    """Optimised poses and the solver's record.

    Attributes
    ----------
    poses : (N, 3)
        Optimised poses.
    chi2 : float
        Final ``sum e^T Omega e`` (no kernel).
    chi2_initial : float
        At the start.
    iterations : int
        LM iterations run.
    status : Status
        ``ok`` when converged (relative cost decrease below ``tol``), else ``questionable``.
    seconds : float
        Wall time.
    history : list of float
        Robust cost after each accepted step.
    """

    poses: np.ndarray
    chi2: float
    chi2_initial: float
    iterations: int
    status: Status
    seconds: float
    history: list[float]


def edge_errors(
    poses: np.ndarray, edges: np.ndarray, meas: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Errors ``(E, 3)`` and Jacobian blocks ``(E, 3, 3)`` w.r.t. the from and to nodes."""
    xi, xj = poses[edges[:, 0]], poses[edges[:, 1]]
    ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    cz, sz = np.cos(meas[:, 2]), np.sin(meas[:, 2])
    dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
    # R_i^T dt and its derivative in theta_i
    lx, ly = ci * dx + si * dy, -si * dx + ci * dy
    dlx, dly = -si * dx + ci * dy, -ci * dx - si * dy
    ux, uy = lx - meas[:, 0], ly - meas[:, 1]
    e = np.column_stack(
        [cz * ux + sz * uy, -sz * ux + cz * uy, wrap_angle(xj[:, 2] - xi[:, 2] - meas[:, 2])]
    )
    n = len(edges)
    # A = R_z^T R_i^T
    a11, a12 = cz * ci - sz * si, cz * si + sz * ci
    a21, a22 = -sz * ci - cz * si, -sz * si + cz * ci
    ji = np.zeros((n, 3, 3))
    jj = np.zeros((n, 3, 3))
    jj[:, 0, 0], jj[:, 0, 1], jj[:, 1, 0], jj[:, 1, 1] = a11, a12, a21, a22
    ji[:, :2, :2] = -jj[:, :2, :2]
    ji[:, 0, 2] = cz * dlx + sz * dly
    ji[:, 1, 2] = -sz * dlx + cz * dly
    ji[:, 2, 2] = -1.0
    jj[:, 2, 2] = 1.0
    return e, ji, jj


def _kernel(e2: np.ndarray, kind: str, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Robust cost rho(e2) and weight rho'(e2) for squared Mahalanobis errors."""
    if kind == "none":
        return e2, np.ones_like(e2)
    if kind == "huber":
        big = e2 > k * k
        r = np.sqrt(e2)
        return np.where(big, 2 * k * r - k * k, e2), np.where(big, k / np.maximum(r, 1e-300), 1.0)
    if kind == "cauchy":
        return k * k * np.log1p(e2 / (k * k)), 1.0 / (1.0 + e2 / (k * k))
    raise InvalidInputError(f"robust must be 'none', 'huber' or 'cauchy', got {kind!r}")


def _normal_equations(
    poses: np.ndarray, g: PoseGraph, w: np.ndarray | None, robust: str, k: float
) -> tuple[sp.csc_matrix, np.ndarray, float, float]:
    e, ji, jj = edge_errors(poses, g.edges, g.measurements)
    om = g.information
    e2 = np.einsum("ni,nij,nj->n", e, om, e)
    rho, wt = _kernel(e2, robust, k)
    omw = om * wt[:, None, None]
    n = len(g)
    blocks = (ji, jj)
    idx = (g.edges[:, 0], g.edges[:, 1])
    rows, cols, vals = [], [], []
    b = np.zeros(3 * n)
    for a in range(2):
        ja_t_om = np.swapaxes(blocks[a], 1, 2) @ omw  # (E, 3, 3)
        ga = np.einsum("nij,nj->ni", ja_t_om, e)
        np.add.at(b, (3 * idx[a][:, None] + np.arange(3)).ravel(), ga.ravel())
        for c in range(2):
            h = ja_t_om @ blocks[c]
            r = 3 * idx[a][:, None, None] + np.arange(3)[None, :, None]
            q = 3 * idx[c][:, None, None] + np.arange(3)[None, None, :]
            rows.append(np.broadcast_to(r, h.shape).ravel())
            cols.append(np.broadcast_to(q, h.shape).ravel())
            vals.append(h.ravel())
    hmat = sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n)
    )
    return hmat, b, float(rho.sum()), float(e2.sum())


def optimize_pose_graph(
    graph: PoseGraph,
    *,
    max_iterations: int = 100,
    tol: float = 1e-9,
    robust: str = "none",
    kernel_width: float = 3.0,
    initial: np.ndarray | None = None,
    watchdog: int = 3,
) -> PoseGraphResult:
    """Levenberg-Marquardt on the graph's poses.

    Parameters
    ----------
    graph : PoseGraph
        Nodes, edges, information matrices, fixed nodes.
    max_iterations : int
        LM iterations at most.
    tol : float
        Stop when the relative cost decrease of an accepted step falls below it.
    robust : {"none", "huber", "cauchy"}
        Kernel on each edge's squared Mahalanobis error, width ``kernel_width`` (in sigmas).
    initial : (N, 3), optional
        Start poses (default: the graph's).
    watchdog : int
        Gauss-Newton steps that may raise the cost before LM takes over.
    """
    t0 = time.perf_counter()
    x = np.array(graph.poses if initial is None else initial, dtype=float)
    n = len(graph)
    if x.shape != (n, 3) or not np.all(np.isfinite(x)):
        raise InvalidInputError(f"initial poses must be finite (N={n}, 3), got {x.shape}")
    free = np.repeat(~graph.fixed, 3)
    if not free.any():
        raise InvalidInputError("every node is fixed")
    hmat, b, cost, chi2 = _normal_equations(x, graph, None, robust, kernel_width)
    chi2_0 = chi2
    # Gauss-Newton with a watchdog (non-monotone: up to `watchdog` steps may raise the cost, as
    # GN's first steps on real graphs do before they converge quadratically), then, if GN has
    # not beaten its best cost by then, monotone Levenberg-Marquardt from the best point.
    best = (cost, x, hmat, b, chi2)
    history = [cost]
    status = Status.QUESTIONABLE
    it, worse, lam_lm, gn = 0, 0, 1e-4, True
    for it in range(1, max_iterations + 1):  # noqa: B007 - the count is returned
        hf = hmat[free][:, free].tocsc()
        d = np.maximum(hf.diagonal(), 1e-12)
        gf = b[free]
        accepted, rel = False, 0.0
        for lam in [0.0] if gn else [lam_lm * 10.0**k for k in range(14)]:
            try:
                dx = splu((hf + sp.diags(lam * d, format="csc")).tocsc()).solve(-gf)
            except RuntimeError:  # singular without damping
                continue
            if not np.all(np.isfinite(dx)):
                continue
            step = np.zeros(3 * n)
            step[free] = dx
            xn = x + step.reshape(n, 3)
            xn[:, 2] = wrap_angle(xn[:, 2])
            hn, bn, cn, c2n = _normal_equations(xn, graph, None, robust, kernel_width)
            if not np.isfinite(cn):
                continue
            if gn or cn < cost:
                rel = (best[0] - cn) / max(best[0], 1e-300)
                x, hmat, b, cost, chi2 = xn, hn, bn, cn, c2n
                if lam > 0:
                    lam_lm = max(lam / 10, 1e-10)
                accepted = True
                break
        if gn:
            if accepted and cost < best[0]:
                worse = 0
                best = (cost, x, hmat, b, chi2)
                history.append(cost)
                if rel < tol:
                    status = Status.OK
                    break
                continue
            worse += 1
            if accepted and worse <= watchdog:
                continue
            gn = False  # GN does not converge from here: LM from the best point
            cost, x, hmat, b, chi2 = best
            continue
        if not accepted:
            status = Status.OK  # no descent left: at a minimum (to machine precision)
            break
        best = (cost, x, hmat, b, chi2)
        history.append(cost)
        if rel < tol:
            status = Status.OK
            break
    cost, x, hmat, b, chi2 = best
    return PoseGraphResult(x, chi2, chi2_0, it, status, time.perf_counter() - t0, history)


def marginal_covariances(
    graph: PoseGraph, poses: np.ndarray, nodes: np.ndarray | None = None
) -> np.ndarray:
    """(K, 3, 3) marginal covariances of ``nodes`` (default: all) at ``poses``.

    Relative to the fixed nodes: the diagonal blocks of the inverse Gauss-Newton Hessian.
    """
    hmat, _, _, _ = _normal_equations(np.asarray(poses, float), graph, None, "none", 1.0)
    n = len(graph)
    free = np.repeat(~graph.fixed, 3)
    lu = splu(hmat[free][:, free].tocsc())
    pos = np.full(3 * n, -1)
    pos[free] = np.arange(int(free.sum()))
    want = np.arange(n) if nodes is None else np.asarray(nodes, int)
    out = np.zeros((want.size, 3, 3))
    for s in range(0, want.size, 256):  # 768 right-hand sides at a time
        chunk = want[s : s + 256]
        cols = (3 * chunk[:, None] + np.arange(3)).ravel()
        keep = pos[cols] >= 0
        rhs = np.zeros((int(free.sum()), cols.size))
        rhs[pos[cols[keep]], np.flatnonzero(keep)] = 1.0
        sol = lu.solve(rhs)
        for k in range(chunk.size):
            c = cols[3 * k : 3 * k + 3]
            if np.all(pos[c] >= 0):
                out[s + k] = sol[pos[c]][:, 3 * k : 3 * k + 3]
    return out


def initialize_lago(graph: PoseGraph) -> np.ndarray:
    """Initial poses by linear approximation (LAGO, Carlone et al. 2014).

    Orientations first: along a spanning tree each edge's angle is unwrapped to the tree's,
    then all ``theta_j - theta_i = z_theta + 2 pi k`` are solved jointly by weighted linear
    least squares; with the orientations fixed the positions are linear too. Gauss-Newton from
    here reaches the global optimum of graphs on which odometry initialisation does not.
    """
    import scipy.sparse.csgraph as csg

    n, e = len(graph), graph.edges
    w = np.maximum(graph.information[:, 2, 2], 1e-12)
    # spanning tree (BFS from a fixed node) gives reference orientations
    adj = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    root = int(np.flatnonzero(graph.fixed)[0])
    order, pred = csg.breadth_first_order(adj, root, directed=False)
    if order.size < n:
        raise InvalidInputError(f"{n - order.size} nodes are not connected to node {root}")
    key = {(int(a), int(b)): k for k, (a, b) in enumerate(e)}
    th_tree = np.zeros(n)
    th_tree[root] = graph.poses[root, 2]
    for v in order[1:]:
        u = int(pred[v])
        k = key.get((u, int(v)))
        if k is not None:
            th_tree[v] = th_tree[u] + graph.measurements[k, 2]
        else:
            th_tree[v] = th_tree[u] - graph.measurements[key[(int(v), u)], 2]
    # each edge's measured angle, unwrapped to the tree's orientations
    d = th_tree[e[:, 1]] - th_tree[e[:, 0]]
    z = graph.measurements[:, 2]
    z = z + 2 * np.pi * np.round((d - z) / (2 * np.pi))
    free = ~graph.fixed
    fidx = np.cumsum(free) - 1

    def solve(a_rows, a_cols, a_vals, m, rhs, wts, fixed_vals):
        a = sp.csr_matrix((a_vals, (a_rows, a_cols)), shape=(m, n))
        af, ax = a[:, free], a[:, ~free]
        r = rhs - ax @ fixed_vals
        wm = sp.diags(wts)
        sol = splu((af.T @ wm @ af).tocsc()).solve(af.T @ (wts * r))
        out = np.empty(n)
        out[free], out[~free] = sol, fixed_vals
        return out

    rows = np.repeat(np.arange(len(e)), 2)
    cols = e.ravel()
    vals = np.tile([-1.0, 1.0], len(e))
    th = solve(rows, cols, vals, len(e), z, w, graph.poses[graph.fixed, 2])
    del fidx
    # positions: t_j - t_i = R(theta_i) t_z, weighted by the xy information (diagonal part)
    c, s_ = np.cos(th[e[:, 0]]), np.sin(th[e[:, 0]])
    tz = graph.measurements[:, :2]
    rx = c * tz[:, 0] - s_ * tz[:, 1]
    ry = s_ * tz[:, 0] + c * tz[:, 1]
    wxy = np.maximum(0.5 * (graph.information[:, 0, 0] + graph.information[:, 1, 1]), 1e-12)
    x = solve(rows, cols, vals, len(e), rx, wxy, graph.poses[graph.fixed, 0])
    y = solve(rows, cols, vals, len(e), ry, wxy, graph.poses[graph.fixed, 1])
    return np.column_stack([x, y, wrap_angle(th)])
