"""Rao-Blackwellized particle filter SLAM on laser scans (GMapping-style; Grisetti et al. 2007).

Each particle carries its own trajectory of graph nodes (a node every ``node_distance`` m or
``node_angle`` rad of odometric motion, the same schedule for all particles) and with it its own
map: the scan points of its nodes placed at its poses. Per node, the odometry increment is
checked by a correlative match of the scan in the heaviest particle's map and replaced by the
matched one where they differ by more than 3 proposal sd (raw odometry jumps by more than any
particle spread covers: 0.3-0.6 m on fr079); then each particle

1. samples its pose around that increment (noise ``alphas``),
2. improves it by scan matching (Gauss-Newton on the likelihood field of its own map near the
   pose: the last ``recent_nodes`` nodes plus up to ``old_nodes`` older nodes within
   ``map_radius`` m — where a loop closes, implicitly), the scan-matched proposal,
3. is weighted by the scan's likelihood in its map at that pose (tempered by ``temper``:
   a scan's beams are not independent),

and the set is resampled (systematic) only when the effective sample size drops under
``neff_ratio`` of the particle count (adaptive resampling). The result is the trajectory of the
heaviest particle; every scan between nodes gets its pose by refinement from its node, as in
:func:`robopercept.slam.laser_slam.laser_slam`, and the same :class:`LaserSlamResult`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.core.status import Status
from robopercept.geometry.angles import wrap_angle
from robopercept.io.carmen import LaserLog
from robopercept.slam.laser_slam import (
    LaserSlamResult,
    _all_scans,
    _graph,
    _info,
    scan_points_local,
)
from robopercept.slam.scan_matching import (
    LikelihoodField,
    MatchResult,
    compose,
    correlative_match,
    refine_poses,
    relative,
)

__all__ = ["rbpf_slam"]

#: m, m, rad: the proposal prior's noise floor (a robot standing still still slips a little)
_SD_FLOOR = np.array([0.005, 0.005, 0.002])


def _node_schedule(odo: np.ndarray, dist: float, angle: float) -> np.ndarray:
    """Scan indices of the nodes: the first scan, then after each ``dist`` m / ``angle`` rad."""
    nodes = [0]
    n = len(odo)
    for i in range(1, n):
        d = relative(odo[nodes[-1]], odo[i])
        if np.hypot(d[0], d[1]) >= dist or abs(d[2]) >= angle or i == n - 1:
            nodes.append(i)
    return np.asarray(nodes)


def rbpf_slam(
    log: LaserLog,
    *,
    n_particles: int = 30,
    alphas: tuple[float, float, float, float] = (0.1, 0.02, 0.1, 0.05),
    node_distance: float = 0.25,
    node_angle: float = 0.25,
    resolution: float = 0.05,
    sigma: float = 0.05,
    recent_nodes: int = 12,
    old_nodes: int = 30,
    map_radius: float = 6.0,
    crop: float = 8.0,
    temper: float = 0.02,
    neff_ratio: float = 0.5,
    beam_step: int | None = None,
    seed: int | np.random.Generator = 0,
    progress: Callable[[int, int], None] | None = None,
) -> LaserSlamResult:
    """Estimate every scan's pose from ``log``'s scans and odometry with a grid RBPF.

    Parameters
    ----------
    log : LaserLog
        Scans and odometry (``odom_poses``), file order.
    n_particles : int
        Particles (trajectories with their maps).
    alphas : 4 floats
        Odometry noise of the proposal's prior: translation sd per m and per rad of rotation,
        rotation sd per rad and per m (``sd_xy = a0 |t| + a1 |r|``, ``sd_th = a2 |r| + a3 |t|``).
    node_distance, node_angle : float
        Odometric motion (m, rad) between filter updates.
    resolution, sigma : float
        Likelihood-field cell size and spread (m).
    recent_nodes, old_nodes, map_radius, crop : int, int, float, float
        A particle's map for matching: its last ``recent_nodes`` nodes, up to ``old_nodes``
        older ones within ``map_radius`` m, their points within ``crop`` m of the pose.
    temper : float
        Exponent on the scan likelihood in the weights.
    neff_ratio : float
        Resample when the effective sample size < ``neff_ratio * n_particles``.
    beam_step : int, optional
        Use every k-th beam (default: about 180 beams per scan).
    seed : int or Generator
        The motion noise and resampling draws.
    progress : callable, optional
        ``progress(done, total)`` over scans.
    """
    if not 1 <= n_particles <= 10_000:
        raise InvalidInputError(f"n_particles must be in [1, 10000], got {n_particles!r}")
    if not 0.0 < neff_ratio <= 1.0:
        raise InvalidInputError(f"neff_ratio must be in (0, 1], got {neff_ratio!r}")
    n = len(log)
    if n < 2:
        raise InvalidInputError("RBPF SLAM needs at least 2 scans")
    t0 = time.perf_counter()
    rng = make_rng(seed)
    step = beam_step or max(1, log.ranges.shape[1] // 180)
    odo = log.odom_poses
    nodes = _node_schedule(odo, node_distance, node_angle)
    k_total = len(nodes)
    pts = [scan_points_local(log.ranges[i], log.angles, log.max_range, step=step) for i in nodes]
    est = np.zeros((n_particles, k_total, 3))
    est[:, 0] = [0.0, 0.0, float(odo[0, 2])]  # map frame = odometry frame at the start
    lw = np.zeros(n_particles)
    resamples = questionable = corrected = 0
    a0, a1, a2, a3 = alphas
    for k in range(1, k_total):
        d = relative(odo[nodes[k - 1]], odo[nodes[k]])
        best = int(np.argmax(lw))
        p = pts[k]
        sel = _map_nodes(
            est[best], k, compose(est[best, k - 1], d), recent_nodes, old_nodes, map_radius
        )
        q = [s_ for s_ in sel if len(pts[s_])]
        tr, rot = float(np.hypot(d[0], d[1])), abs(float(d[2]))
        sd = np.array([a0 * tr + a1 * rot, a0 * tr + a1 * rot, a2 * rot + a3 * tr]) + _SD_FLOOR
        if not q or len(p) < 10:
            est[:, k] = compose(est[:, k - 1], d + rng.normal(0.0, 1.0, (n_particles, 3)) * sd)
            continue
        nid = np.concatenate([np.full(len(pts[s_]), s_) for s_ in q])
        local = np.vstack([pts[s_] for s_ in q])
        pose = est[:, nid]  # (P, M, 3): each point placed by its node's pose in each particle
        c, s_ = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        world = np.stack(
            [
                pose[..., 0] + c * local[:, 0] - s_ * local[:, 1],
                pose[..., 1] + s_ * local[:, 0] + c * local[:, 1],
            ],
            axis=-1,
        )
        # odometry can be off by more than the particles' spread (0.3-0.6 m jumps on fr079): the
        # heaviest particle's correlative match against its map corrects the increment first
        m = _coarse_match(world[best], p, compose(est[best, k - 1], d), crop, resolution)
        if m is None:
            questionable += 1
        else:
            dm = relative(est[best, k - 1], m.pose)
            off = np.abs(dm - d)
            off[2] = abs(wrap_angle(off[2]))
            if np.any(off > 3 * sd):  # odometry is off by more than the proposal covers
                d = dm
                corrected += 1
        priors = compose(est[:, k - 1], d + rng.normal(0.0, 1.0, (n_particles, 3)) * sd)
        stack = _FieldStack(world, priors[:, :2].mean(axis=0), crop, resolution, sigma)
        x, val = stack.refine(p, priors)
        est[:, k] = x
        lw += temper * np.sum(np.log(0.9 * val + 0.1), axis=1)
        lw -= lw.max()
        w = np.exp(lw)
        w /= w.sum()
        if 1.0 / np.sum(w**2) < neff_ratio * n_particles:
            u = (rng.random() + np.arange(n_particles)) / n_particles
            idx = np.minimum(np.searchsorted(np.cumsum(w), u), n_particles - 1)
            est = est[idx]
            lw = np.zeros(n_particles)
            resamples += 1
        if progress is not None and k % 20 == 0:
            progress(int(nodes[k]), n)
    best = int(np.argmax(lw))
    node_est = list(est[best])
    poses = _all_scans(
        log,
        list(nodes),
        node_est,
        lambda i: _scan_pts(log, i, step),
        resolution,
        sigma,
        recent_nodes,
    )
    if progress is not None:
        progress(n, n)
    edges = [(q, q + 1) for q in range(k_total - 1)]
    meas = [relative(node_est[q], node_est[q + 1]) for q in range(k_total - 1)]
    g = _graph(node_est, edges, meas, [_info(0.02, np.radians(0.5))] * len(edges))
    return LaserSlamResult(
        log.stamps.copy(),
        poses,
        nodes,
        g,
        0,
        0,
        questionable,
        time.perf_counter() - t0,
        meta={"resamples": resamples, "particles": n_particles, "odometry_corrected": corrected},
    )


def _scan_pts(log: LaserLog, i: int, step: int) -> np.ndarray:
    return scan_points_local(log.ranges[i], log.angles, log.max_range, step=step)


def _coarse_match(
    world: np.ndarray, p: np.ndarray, prior: np.ndarray, crop: float, resolution: float
) -> MatchResult | None:
    """Correlative match of scan ``p`` in map points ``world`` near ``prior`` (None: no match).

    A 0.3 m / 0.25 rad window, widened to 0.8 m / 0.4 rad when the best pose lies on its edge
    (as the front end of :func:`robopercept.slam.laser_slam.laser_slam`).
    """
    w = world[np.abs(world - prior[:2]).max(axis=1) < crop]
    if len(w) < 10:
        return None
    f = LikelihoodField(w, resolution=resolution, sigma=0.05, margin=1.0)
    m = correlative_match(f, p, prior, window_xy=0.3, window_theta=0.25, min_score=0.3)
    if m.status != Status.OK and m.score >= 0.3:
        m = correlative_match(f, p, prior, window_xy=0.8, window_theta=0.4, min_score=0.3)
    return m if m.status == Status.OK else None


def _map_nodes(
    traj: np.ndarray, k: int, prior: np.ndarray, recent: int, old: int, radius: float
) -> list[int]:
    """The nodes (before ``k``) of the particles' maps for matching at node ``k``.

    The last ``recent`` ones and up to ``old`` older ones within ``radius`` m of ``prior`` (on
    trajectory ``traj``, the heaviest particle's: all particles match against the same nodes).
    """
    lo = max(0, k - recent)
    sel = list(range(lo, k))
    if lo > 0:
        near = np.flatnonzero(np.hypot(*(traj[:lo, :2] - prior[:2]).T) < radius)
        if near.size > old:
            near = near[np.linspace(0, near.size - 1, old).astype(int)]
        sel = [*near.tolist(), *sel]
    return sel


class _FieldStack:
    """Likelihood fields ``exp(-d^2 / 2 sigma^2)`` of P particles' map points ``(P, M, 2)``.

    On one shared window (``half`` m around ``center``), from one distance transform of the
    stacked grids; values and gradients are bilinear, computed only where looked up.
    """

    _PAD = 12  # rows between the stacked grids: the transform must not leak between particles

    def __init__(
        self, world: np.ndarray, center: np.ndarray, half: float, resolution: float, sigma: float
    ) -> None:
        import cv2

        n_p = world.shape[0]
        size = int(np.ceil(2 * half / resolution)) + 1
        self.origin = center - half
        self.res, self.sigma, self.size = resolution, sigma, size
        ij = np.floor((world - self.origin) / resolution).astype(np.int64)
        inside = np.all((ij >= 0) & (ij < size), axis=-1)
        pid = np.broadcast_to(np.arange(n_p)[:, None], inside.shape)
        occ = np.full((n_p, size + self._PAD, size), 255, np.uint8)
        occ[pid[inside], ij[..., 1][inside], ij[..., 0][inside]] = 0
        flat = occ.reshape(n_p * (size + self._PAD), size)
        d = cv2.distanceTransform(flat, cv2.DIST_L2, cv2.DIST_MASK_5)
        self.dist = d.reshape(n_p, size + self._PAD, size)[:, :size] * np.float32(resolution)

    def _field(self, pid: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        ok = (i >= 0) & (i < self.size) & (j >= 0) & (j < self.size)
        d = self.dist[pid, np.clip(i, 0, self.size - 1), np.clip(j, 0, self.size - 1)]
        return np.where(ok, np.exp(-0.5 * (d / self.sigma) ** 2), 0.0)

    def bilinear(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Field values ``(P, M)`` and gradients ``(P, M, 2)`` (per m) at points ``(P, M, 2)``.

        Particle ``p``'s points in particle ``p``'s field.
        """
        g = (xy - self.origin) / self.res - 0.5
        j0 = np.floor(g[..., 0]).astype(np.int64)
        i0 = np.floor(g[..., 1]).astype(np.int64)
        fx, fy = g[..., 0] - j0, g[..., 1] - i0
        pid = np.broadcast_to(np.arange(xy.shape[0])[:, None], i0.shape)
        v00, v01 = self._field(pid, i0, j0), self._field(pid, i0, j0 + 1)
        v10, v11 = self._field(pid, i0 + 1, j0), self._field(pid, i0 + 1, j0 + 1)
        val = (1 - fy) * ((1 - fx) * v00 + fx * v01) + fy * ((1 - fx) * v10 + fx * v11)
        gx = ((1 - fy) * (v01 - v00) + fy * (v11 - v10)) / self.res
        gy = ((1 - fx) * (v10 - v00) + fx * (v11 - v01)) / self.res
        return val, np.stack([gx, gy], axis=-1)

    def values(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear field values ``(P, M)`` at points ``(P, M, 2)``."""
        return self.bilinear(xy)[0]

    def refine(
        self, pts: np.ndarray, poses: np.ndarray, iterations: int = 10
    ) -> tuple[np.ndarray, np.ndarray]:
        """Gauss-Newton for every particle at once (:func:`refine_poses`, own fields)."""
        return refine_poses(self.bilinear, pts, poses, iterations)
