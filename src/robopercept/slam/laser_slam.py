"""Laser SLAM from raw odometry and scans: scan matching and pose-graph SLAM with loop closure.

Front end: a node every ``node_distance`` m or ``node_angle`` rad of odometric motion; each
node's scan is matched (correlative search + Gauss-Newton on a likelihood field) against a
local map of the last ``local_nodes`` nodes, from the odometry prediction. Consecutive nodes
are joined by the matched relative pose. Loop closure: every ``loop_every``-th node is matched
against submaps around older nodes within ``loop_radius`` m of its current estimate (the nearest
node of each of up to ``loop_candidates`` earlier visits of the place), in a wide window; a match with a high score adds an edge and the graph is re-optimised (plain least
squares: a verified closure starts far from the drifted estimate, and a robust kernel would
discard exactly the closures that matter; loop edges whose chi-square at the optimum exceeds
``loop_chi2`` are dropped and the graph re-solved). At the end every scan — not only the
nodes — gets its pose by refining the odometry prediction from its node against that node's
local map: the relation metric is scored on all scans.
``method="scan-matching"`` stops after the front end (no loop closure), the baseline the
benchmark reports as "scan matching only".
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.io.carmen import LaserLog
from robopercept.io.posegraph import PoseGraph
from robopercept.slam.pose_graph import edge_errors, optimize_pose_graph
from robopercept.slam.scan_matching import (
    LikelihoodField,
    compose,
    correlative_match,
    relative,
    transform_points,
)

__all__ = ["LaserSlamResult", "laser_slam", "scan_points_local"]


@dataclass
class LaserSlamResult:
    """Poses of every scan and the graph behind them.

    Attributes
    ----------
    stamps : (N,)
        The log's scan stamps (file order).
    poses : (N, 3)
        Estimated laser pose of every scan.
    nodes : (K,) int
        Scan index of each graph node.
    graph : PoseGraph
        The optimised graph (node poses, odometry/scan-match and loop edges).
    loop_closures : int
        Loop edges accepted.
    """

    stamps: np.ndarray
    poses: np.ndarray
    nodes: np.ndarray
    graph: PoseGraph
    loop_closures: int
    loop_candidates: int
    matches_questionable: int
    seconds: float
    status: Status = Status.OK
    meta: dict[str, float] = field(default_factory=dict)


def scan_points_local(
    ranges: np.ndarray, angles: np.ndarray, max_range: float, *, usable: float = 30.0, step: int = 1
) -> np.ndarray:
    """Returns of one scan as laser-frame points ``(M, 2)``.

    No-return readings and readings beyond ``usable`` m are dropped; every ``step``-th beam.
    """
    r = np.asarray(ranges, float)[::step]
    a = np.asarray(angles, float)[::step]
    ok = np.isfinite(r) & (r > 0.05) & (r < min(max_range, usable))
    return np.column_stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])])


def _info(sd_xy: float, sd_th: float) -> np.ndarray:
    return np.diag([1 / sd_xy**2, 1 / sd_xy**2, 1 / sd_th**2])


def laser_slam(
    log: LaserLog,
    *,
    method: str = "graph",
    node_distance: float = 0.25,
    node_angle: float = 0.25,
    resolution: float = 0.05,
    sigma: float = 0.05,
    local_nodes: int = 12,
    loop_every: int = 2,
    loop_radius: float = 5.0,
    loop_separation: int = 40,
    loop_window: float = 1.0,
    loop_window_theta: float = 0.35,
    loop_min_score: float = 0.7,
    loop_chi2: float = 50.0,
    loop_candidates: int = 3,
    beam_step: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> LaserSlamResult:
    """Estimate every scan's pose from ``log``'s scans and odometry (file order).

    Parameters
    ----------
    method : {"graph", "scan-matching"}
        With or without loop closure.
    node_distance, node_angle : float
        Odometric motion (m, rad) between graph nodes.
    resolution, sigma : float
        Likelihood-field cell size and spread (m).
    loop_every, loop_separation : int
        Loop search at every k-th node, against nodes at least this many nodes older.
    loop_radius, loop_window, loop_window_theta : float
        Candidates within this many m of the current estimate; search window (m, rad).
    loop_candidates : int
        Earlier visits of the place tried per loop search (nearest first).
    loop_min_score, loop_chi2 : float
        A closure needs this match score; loop edges whose chi-square at the optimum exceeds
        ``loop_chi2`` are dropped and the graph re-solved.
    beam_step : int, optional
        Use every k-th beam (default: about 180 beams per scan).
    progress : callable, optional
        ``progress(done, total)`` over scans.
    """
    if method not in ("graph", "scan-matching"):
        raise InvalidInputError(f"method must be 'graph' or 'scan-matching', got {method!r}")
    t0 = time.perf_counter()
    n = len(log)
    if n < 2:
        raise InvalidInputError("laser SLAM needs at least 2 scans")
    step = beam_step or max(1, log.ranges.shape[1] // 180)
    odo = log.odom_poses
    pts_cache: dict[int, np.ndarray] = {}

    def pts(i: int) -> np.ndarray:
        if i not in pts_cache:
            pts_cache[i] = scan_points_local(log.ranges[i], log.angles, log.max_range, step=step)
        return pts_cache[i]

    nodes = [0]
    est = [np.array([0.0, 0.0, float(odo[0, 2])])]  # map frame = odometry frame at the start
    edges: list[tuple[int, int]] = []
    meas: list[np.ndarray] = []
    infos: list[np.ndarray] = []
    questionable = 0
    loops = cands = 0
    rejected = [0]
    info_odo = _info(0.05, np.radians(2.0))

    def local_field(k_end: int, k_start: int) -> LikelihoodField | None:
        world = [transform_points(est[k], pts(nodes[k])) for k in range(k_start, k_end + 1)]
        world = [w for w in world if len(w)]
        if not world:
            return None
        return LikelihoodField(np.vstack(world), resolution=resolution, sigma=sigma, margin=1.0)

    def optimise() -> None:
        # plain least squares (a verified loop edge starts far from the drifted estimate, a
        # robust kernel would discard exactly the closures that matter), then loop edges that
        # disagree with the optimum (chi2 > loop_chi2) are dropped and the graph re-solved
        for _ in range(3):
            g = _graph(est, edges, meas, infos)
            r = optimize_pose_graph(g, max_iterations=30)
            for k in range(len(est)):
                est[k] = r.poses[k]
            e, _, _ = edge_errors(r.poses, g.edges, g.measurements)
            chi = np.einsum("ni,nij,nj->n", e, g.information, e)
            bad = [
                q for q in range(len(edges)) if edges[q][1] - edges[q][0] > 1 and chi[q] > loop_chi2
            ]
            if not bad:
                return
            for q in sorted(bad, reverse=True):
                del edges[q], meas[q], infos[q]
            rejected[0] += len(bad)

    field_cache = (-1, None)
    for i in range(1, n):
        d = relative(odo[nodes[-1]], odo[i])
        if np.hypot(d[0], d[1]) < node_distance and abs(d[2]) < node_angle and i < n - 1:
            continue
        k = len(nodes) - 1
        if field_cache[0] != k:
            field_cache = (k, local_field(k, max(0, k - local_nodes + 1)))
        prior = compose(est[k], d)
        f = field_cache[1]
        p = pts(i)
        if f is not None and len(p) >= 10:
            m = correlative_match(f, p, prior, window_xy=0.3, window_theta=0.25, min_score=0.3)
            if m.status != Status.OK and m.score >= 0.3:
                # the best pose is on the window's edge: odometry is off by more than the
                # window (it happens: 0.3-0.6 m on fr079); search a wider one
                m = correlative_match(f, p, prior, window_xy=0.8, window_theta=0.4, min_score=0.3)
            pose = m.pose if m.status == Status.OK else prior
            questionable += m.status != Status.OK
        else:
            pose, m = prior, None
        nodes.append(i)
        est.append(pose)
        edges.append((k, k + 1))
        meas.append(relative(est[k], pose))
        infos.append(
            info_odo if m is None or m.status != Status.OK else _info(0.02, np.radians(0.5))
        )
        if method == "graph" and (k + 1) % loop_every == 0 and k + 1 > loop_separation:
            added = _close_loops(
                k + 1,
                est,
                nodes,
                pts,
                loop_radius,
                loop_separation,
                loop_window,
                loop_window_theta,
                loop_min_score,
                resolution,
                edges,
                meas,
                infos,
                loop_candidates,
            )
            cands += added[1]
            if added[0]:
                loops += added[0]
                optimise()
                field_cache = (-1, None)
        if progress is not None and len(nodes) % 50 == 0:
            progress(i, n)
    if method == "graph":
        optimise()
    poses = _all_scans(log, nodes, est, pts, resolution, sigma, local_nodes)
    if progress is not None:
        progress(n, n)
    g = _graph(est, edges, meas, infos)
    return LaserSlamResult(
        log.stamps.copy(),
        poses,
        np.asarray(nodes),
        g,
        loops,
        cands,
        questionable,
        time.perf_counter() - t0,
        meta={"loop_edges_rejected": rejected[0]},
    )


def _graph(est, edges, meas, infos) -> PoseGraph:
    k = len(est)
    return PoseGraph(
        np.arange(k),
        np.asarray(est, float),
        np.asarray(edges, int).reshape(-1, 2),
        np.asarray(meas, float).reshape(-1, 3),
        np.asarray(infos, float).reshape(-1, 3, 3),
        np.arange(k) == 0,
    )


def _close_loops(
    k,
    est,
    nodes,
    pts,
    radius,
    separation,
    window,
    window_th,
    min_score,
    resolution,
    edges,
    meas,
    infos,
    max_candidates=1,
) -> tuple[int, int]:
    pos = np.asarray(est)[:, :2]
    old = np.arange(k - separation)
    if old.size == 0:
        return 0, 0
    dist = np.hypot(*(pos[old] - pos[k]).T)
    inside = dist < radius
    near, dnear = old[inside], dist[inside]
    if near.size == 0:
        return 0, 0
    p = pts(nodes[k])
    if len(p) < 30:
        return 0, 1
    # one candidate per earlier visit of the place (runs of nearby nodes split where the node
    # index jumps), nearest visits first: the nearest node alone is usually the last visit, and a
    # map whose long loop is never tried stays bent however consistent its edges are
    visits = np.split(np.arange(near.size), np.flatnonzero(np.diff(near) > _VISIT_GAP) + 1)
    best = sorted((int(v[np.argmin(dnear[v])]) for v in visits), key=lambda i: dnear[i])
    added = 0
    for i in best[:max_candidates]:
        c = int(near[i])
        lo, hi = max(0, c - 6), min(k - separation, c + 6)
        world = [transform_points(est[j], pts(nodes[j])) for j in range(lo, hi + 1)]
        world = [w for w in world if len(w)]
        if not world:
            continue
        f = LikelihoodField(
            np.vstack(world), resolution=resolution, sigma=0.05, margin=window + 0.5
        )
        m = correlative_match(
            f, p, est[k], window_xy=window, window_theta=window_th, min_score=min_score
        )
        if m.status != Status.OK or np.sqrt(np.linalg.eigvalsh(m.covariance[:2, :2])[-1]) > 0.05:
            continue
        edges.append((c, k))
        meas.append(relative(est[c], m.pose))
        infos.append(_info(0.03, np.radians(1.0)))
        added += 1
    return added, min(len(best), max_candidates)


#: node-index jump that separates two visits of a place
_VISIT_GAP = 3


def _all_scans(log, nodes, est, pts, resolution, sigma, local_nodes) -> np.ndarray:
    """Every scan's pose: its node's pose + odometry, refined against the node's local map."""
    n = len(log)
    node_of = np.searchsorted(np.asarray(nodes), np.arange(n), side="right") - 1
    poses = np.zeros((n, 3))
    odo = log.odom_poses
    fields: dict[int, LikelihoodField | None] = {}
    for i in range(n):
        k = int(node_of[i])
        if nodes[k] == i:
            poses[i] = est[k]
            continue
        prior = compose(est[k], relative(odo[nodes[k]], odo[i]))
        if k not in fields:
            lo, hi = max(0, k - local_nodes // 2), min(len(nodes) - 1, k + local_nodes // 2)
            world = [transform_points(est[j], pts(nodes[j])) for j in range(lo, hi + 1)]
            world = [w for w in world if len(w)]
            fields = {
                k: LikelihoodField(np.vstack(world), resolution=resolution, sigma=sigma, margin=1.0)
                if world
                else None
            }
        f = fields[k]
        p = pts(i)
        if f is None or len(p) < 10:
            poses[i] = prior
            continue
        x, score = f.refine(p, prior, iterations=8)
        poses[i] = x if score > 0.3 and np.hypot(*(x[:2] - prior[:2])) < 0.3 else prior
    return poses
