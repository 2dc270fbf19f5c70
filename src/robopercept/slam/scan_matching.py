"""2-D scan matching: correlative search, Gauss-Newton on a likelihood field, point-to-line ICP.

Every matcher returns a :class:`MatchResult` with a quality status.

The likelihood field of a set of map points is ``exp(-d^2 / (2 sigma^2))`` with ``d`` the
distance to the nearest point (a distance transform on a grid). The correlative matcher
(Olson 2009) scores every candidate pose in a window — all candidates at once — coarse to fine;
its covariance comes from the score surface around the best candidate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry.angles import wrap_angle
from robopercept.geometry.kinematics import compose_poses as compose
from robopercept.geometry.kinematics import relative_poses as relative

__all__ = [
    "LikelihoodField",
    "MatchResult",
    "compose",
    "correlative_match",
    "icp_point_to_line",
    "relative",
    "transform_points",
]


@cache
def _bilinear_kernel() -> Callable[..., None] | None:
    """The compiled :func:`robopercept.slam._field_kernels.bilinear`, or None without numba."""
    from robopercept.core.jit import optional_kernel

    return optional_kernel("robopercept.slam._field_kernels", "bilinear")


def transform_points(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points ``(M, 2)`` in the frame ``pose`` -> world; ``pose (P, 3)`` gives ``(P, M, 2)``."""
    p = np.asarray(pose, float)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    x = p[..., 0, None] + c[..., None] * pts[:, 0] - s[..., None] * pts[:, 1]
    y = p[..., 1, None] + s[..., None] * pts[:, 0] + c[..., None] * pts[:, 1]
    return np.stack([x, y], axis=-1)


@dataclass(frozen=True)
class MatchResult:
    """A scan-matching result.

    Attributes
    ----------
    pose : (3,)
        The scan's pose in the map frame.
    score : float
        Mean likelihood-field value of the scan's points (0..1), or the ICP inlier fraction.
    covariance : (3, 3)
        From the score surface (correlative) or the Gauss-Newton Hessian (ICP).
    status : Status
        ``ok``, ``questionable`` (low score or ambiguous) or ``failed``.
    """

    pose: np.ndarray
    score: float
    covariance: np.ndarray
    status: Status


class LikelihoodField:
    """A likelihood field over map points ``(K, 2)`` (m), on a grid of ``resolution`` m."""

    def __init__(
        self,
        points: np.ndarray,
        *,
        resolution: float = 0.05,
        sigma: float = 0.1,
        margin: float = 3.0,
    ) -> None:
        import cv2

        pts = np.asarray(points, float)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] == 0:
            raise InvalidInputError(f"map points must be (K >= 1, 2), got {pts.shape}")
        self.resolution, self.sigma = resolution, sigma
        self.origin = pts.min(axis=0) - margin
        size = np.ceil((pts.max(axis=0) + margin - self.origin) / resolution).astype(int) + 1
        if size.prod() > 4e7:
            raise InvalidInputError(f"likelihood field of {size[0]} x {size[1]} cells is too large")
        self.shape = (int(size[1]), int(size[0]))  # rows (y), cols (x)
        occ = np.full(self.shape, 255, np.uint8)
        ij = np.floor((pts - self.origin) / resolution).astype(int)
        occ[ij[:, 1], ij[:, 0]] = 0
        d = cv2.distanceTransform(occ, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * resolution
        self.field = np.exp(-0.5 * (d / sigma) ** 2).astype(np.float32)
        self._pad = np.pad(self.field, 1)

    def lookup(self, xy: np.ndarray) -> np.ndarray:
        """Nearest-cell field values at world points ``(..., 2)`` (0 outside)."""
        ij = np.floor((xy - self.origin) / self.resolution).astype(np.int64)
        i = np.clip(ij[..., 1] + 1, 0, self.shape[0] + 1)
        j = np.clip(ij[..., 0] + 1, 0, self.shape[1] + 1)
        return self._pad[i, j]

    def bilinear(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear field values ``(...)`` and gradients ``(..., 2)`` (per m) at ``(..., 2)``."""
        kernel = _bilinear_kernel()
        if kernel is not None:
            pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
            val, grad = np.empty(len(pts)), np.empty((len(pts), 2))
            kernel(self._pad, *map(float, self.origin), float(self.resolution), pts, val, grad)
            return val.reshape(xy.shape[:-1]), grad.reshape(xy.shape)
        g = (xy - self.origin) / self.resolution - 0.5
        j0, i0 = np.floor(g[..., 0]).astype(np.int64), np.floor(g[..., 1]).astype(np.int64)
        fx, fy = g[..., 0] - j0, g[..., 1] - i0
        i0c, j0c = np.clip(i0 + 1, 0, self.shape[0]), np.clip(j0 + 1, 0, self.shape[1])
        f = self._pad
        v00, v01 = f[i0c, j0c], f[i0c, j0c + 1]
        v10, v11 = f[i0c + 1, j0c], f[i0c + 1, j0c + 1]
        val = (1 - fy) * ((1 - fx) * v00 + fx * v01) + fy * ((1 - fx) * v10 + fx * v11)
        gx = ((1 - fy) * (v01 - v00) + fy * (v11 - v10)) / self.resolution
        gy = ((1 - fx) * (v10 - v00) + fx * (v11 - v01)) / self.resolution
        return val, np.stack([gx, gy], axis=-1)

    def refine_many(
        self, pts: np.ndarray, poses: np.ndarray, iterations: int = 10
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`refine` from every pose ``(P, 3)`` at once: the poses and values ``(P, M)``."""
        return refine_poses(self.bilinear, pts, poses, iterations)

    def refine(
        self, pts: np.ndarray, pose: np.ndarray, iterations: int = 10
    ) -> tuple[np.ndarray, float]:
        """Gauss-Newton on ``sum (1 - field)^2`` from ``pose``; returns the pose and mean field."""
        x = np.asarray(pose, float).copy()
        for _ in range(iterations):
            w = transform_points(x, pts)
            val, grad = self.bilinear(w)
            c, s = np.cos(x[2]), np.sin(x[2])
            dwdth = np.column_stack([-s * pts[:, 0] - c * pts[:, 1], c * pts[:, 0] - s * pts[:, 1]])
            jac = np.column_stack([grad[:, 0], grad[:, 1], np.sum(grad * dwdth, axis=1)])
            r = 1.0 - val
            h = jac.T @ jac + 1e-6 * np.eye(3)
            dx = np.linalg.solve(h, jac.T @ r)
            if not np.all(np.isfinite(dx)):
                break
            xn = x + dx
            if np.mean(self.bilinear(transform_points(xn, pts))[0]) < np.mean(val):
                break
            x = xn
            if np.abs(dx[:2]).max() < 1e-4 and abs(dx[2]) < 1e-4:
                break
        x[2] = wrap_angle(x[2])
        return x, float(np.mean(self.bilinear(transform_points(x, pts))[0]))


def refine_poses(
    bilinear: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    pts: np.ndarray,
    poses: np.ndarray,
    iterations: int = 10,
) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton on ``sum (1 - field)^2`` for many poses at once.

    ``bilinear(xy (P, M, 2)) -> (values (P, M), gradients (P, M, 2))`` is the field; ``pts``
    ``(M, 2)`` the laser-frame points. A pose moves only while its mean value improves. Returns
    the poses ``(P, 3)`` and the field values ``(P, M)`` at them.
    """
    x = np.asarray(poses, float).copy()
    live = np.ones(len(x), bool)
    val, grad = bilinear(transform_points(x, pts))
    for _ in range(iterations):
        c, s = np.cos(x[:, 2, None]), np.sin(x[:, 2, None])
        dwx = -s * pts[:, 0] - c * pts[:, 1]
        dwy = c * pts[:, 0] - s * pts[:, 1]
        jac = np.stack([grad[..., 0], grad[..., 1], grad[..., 0] * dwx + grad[..., 1] * dwy], -1)
        h = np.einsum("pmi,pmj->pij", jac, jac) + 1e-6 * np.eye(3)
        dx = np.linalg.solve(h, np.einsum("pmi,pm->pi", jac, 1.0 - val)[..., None])[..., 0]
        dx[~np.all(np.isfinite(dx), axis=1)] = 0.0
        xn = x + dx
        val_n, grad_n = bilinear(transform_points(xn, pts))  # the next step's, where it moves
        better = val_n.mean(axis=1) >= val.mean(axis=1)
        step = live & better
        x[step] = xn[step]
        val[step], grad[step] = val_n[step], grad_n[step]
        live &= better & ~((np.abs(dx[:, :2]).max(axis=1) < 1e-4) & (np.abs(dx[:, 2]) < 1e-4))
        if not live.any():
            break
    x[:, 2] = wrap_angle(x[:, 2])
    return x, bilinear(transform_points(x, pts))[0]


def correlative_match(
    field: LikelihoodField,
    pts: np.ndarray,
    prior: np.ndarray,
    *,
    window_xy: float = 0.3,
    window_theta: float = 0.3,
    min_score: float = 0.5,
    refine: bool = True,
) -> MatchResult:
    """Best pose of scan points ``pts`` (laser frame, ``(M, 2)``) in ``field`` near ``prior``.

    Coarse search (2 cells, ~1 deg) over the whole window, then a fine search (half a cell,
    ~0.25 deg) around the best coarse candidates, then Gauss-Newton on the bilinear field.
    Status ``questionable`` when the score is below ``min_score`` or the best pose lies on
    the window's edge.
    """
    pts = np.asarray(pts, float)
    if pts.shape[0] < 5:
        return MatchResult(np.asarray(prior, float), 0.0, np.eye(3), Status.FAILED)
    res = field.resolution
    r_max = float(np.max(np.hypot(pts[:, 0], pts[:, 1])))
    dth_fine = max(min(res / max(r_max, 1.0), np.radians(0.5)), np.radians(0.1))

    def grid_search(center: np.ndarray, wxy: float, wth: float, sxy: float, sth: float):
        ox = np.arange(-wxy, wxy + 1e-9, sxy)
        oth = np.arange(-wth, wth + 1e-9, sth)
        cand = np.stack(np.meshgrid(ox, ox, oth, indexing="ij"), axis=-1).reshape(-1, 3)
        cand = center + cand
        # rotate the points once per angle, then translate: (A, M, 2)
        c, s = np.cos(cand[:, 2]), np.sin(cand[:, 2])
        wx = cand[:, 0, None] + c[:, None] * pts[:, 0] - s[:, None] * pts[:, 1]
        wy = cand[:, 1, None] + s[:, None] * pts[:, 0] + c[:, None] * pts[:, 1]
        sc = field.lookup(np.stack([wx, wy], axis=-1)).mean(axis=1)
        return cand, sc

    prior = np.asarray(prior, float)
    sxy_c, sth_c = 2 * res, max(2 * dth_fine, np.radians(1.0))
    cand, sc = grid_search(prior, window_xy, window_theta, sxy_c, sth_c)
    top = np.argsort(sc)[-3:]
    best_c, best_s, fine = None, -1.0, []
    for k in top:
        c2, s2 = grid_search(cand[k], sxy_c, sth_c, res / 2, dth_fine)
        fine.append((c2, s2))
        i = int(np.argmax(s2))
        if s2[i] > best_s:
            best_c, best_s = c2[i], float(s2[i])
    c2 = np.vstack([f[0] for f in fine])
    s2 = np.concatenate([f[1] for f in fine])
    # covariance from the score surface (Olson 2009): candidates weighted by exp(scale * score)
    w = np.exp((s2 - best_s) / 0.01)
    d = c2 - best_c
    d[:, 2] = wrap_angle(d[:, 2])
    cov = (d * w[:, None]).T @ d / w.sum() + np.diag(
        [(res / 4) ** 2, (res / 4) ** 2, dth_fine**2 / 4]
    )
    pose = np.asarray(best_c, float)
    if refine:
        pose, best_s = field.refine(pts, pose)
    edge = (
        np.any(np.abs(relative(prior, pose)[:2]) > window_xy - sxy_c)
        or abs(wrap_angle(pose[2] - prior[2])) > window_theta - sth_c
    )
    status = Status.OK if best_s >= min_score and not edge else Status.QUESTIONABLE
    return MatchResult(pose, best_s, cov, status)


def icp_point_to_line(
    reference: np.ndarray,
    points: np.ndarray,
    initial: np.ndarray,
    *,
    max_distance: float = 0.3,
    iterations: int = 30,
    min_inliers: float = 0.5,
) -> MatchResult:
    """Point-to-line ICP of ``points`` (laser frame) against ``reference`` (world, ``(K, 2)``).

    Each point is paired with its nearest reference point (k-d tree) and the line through that
    point's two nearest neighbours; pairs farther than ``max_distance`` are dropped. Status
    ``questionable`` if fewer than ``min_inliers`` of the points pair up.
    """
    from scipy.spatial import cKDTree

    ref = np.asarray(reference, float)
    pts = np.asarray(points, float)
    if ref.shape[0] < 3 or pts.shape[0] < 3:
        return MatchResult(np.asarray(initial, float), 0.0, np.eye(3), Status.FAILED)
    tree = cKDTree(ref)
    x = np.asarray(initial, float).copy()
    frac, h = 0.0, np.eye(3)
    for _ in range(iterations):
        w = transform_points(x, pts)
        dist, idx = tree.query(w, k=2)
        ok = dist[:, 0] < max_distance
        frac = float(ok.mean())
        if ok.sum() < 3:
            return MatchResult(x, frac, np.eye(3), Status.FAILED)
        a, b = ref[idx[ok, 0]], ref[idx[ok, 1]]
        t = b - a
        n = np.column_stack([-t[:, 1], t[:, 0]])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        p = w[ok]
        r = np.sum((p - a) * n, axis=1)
        c, s = np.cos(x[2]), np.sin(x[2])
        q = pts[ok]
        dpdth = np.column_stack([-s * q[:, 0] - c * q[:, 1], c * q[:, 0] - s * q[:, 1]])
        jac = np.column_stack([n[:, 0], n[:, 1], np.sum(n * dpdth, axis=1)])
        h = jac.T @ jac + 1e-9 * np.eye(3)
        dx = -np.linalg.solve(h, jac.T @ r)
        x = x + dx
        x[2] = wrap_angle(x[2])
        if np.abs(dx[:2]).max() < 1e-5 and abs(dx[2]) < 1e-6:
            break
    sigma2 = float(np.mean(r**2)) if r.size else 1.0
    cov = sigma2 * np.linalg.inv(h)
    status = Status.OK if frac >= min_inliers else Status.QUESTIONABLE
    return MatchResult(x, frac, cov, status)
