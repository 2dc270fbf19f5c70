"""Monte Carlo localization of a laser robot on an occupancy grid.

Likelihood-field (Thrun et al., Probabilistic Robotics 6.4) and beam (6.3, ray-cast by
sphere tracing on the distance field) sensor models. Odometry motion model (sample_motion_model_
odometry, alphas). KLD-sampling (Fox 2003) sets the particle count after each update from the
number of occupied histogram bins; augmented MCL (w_slow / w_fast) injects uniform particles
over free space when the measurement likelihood drops — global localization and kidnapped-
robot recovery. Vectorised over particles and beams.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.stats import norm

from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.core.status import Status
from robopercept.geometry.angles import wrap_angle
from robopercept.io.carmen import LaserLog
from robopercept.slam.laser_slam import scan_points_local
from robopercept.slam.scan_matching import (
    LikelihoodField,
    compose,
    correlative_match,
    relative,
)
from robopercept.types import GridMap

__all__ = [
    "SENSOR_MODELS",
    "BeamModel",
    "GridMcl",
    "GridMclResult",
    "LikelihoodFieldModel",
    "grid_mcl",
]


class _GridSensorModel:
    """The map lookups both sensor models share.

    The distance (m) to the nearest obstacle per cell, the free cells to place particles in,
    world -> cell indexing of (M, B) arrays.
    """

    def __init__(
        self, grid: GridMap, *, max_range: float, occupied: float = 0.65, free: float = 0.35
    ) -> None:
        import cv2

        p = grid.probability()
        occ = p >= occupied
        if not occ.any():
            raise InvalidInputError("the map has no occupied cell")
        d = cv2.distanceTransform((~occ).astype(np.uint8) * 255, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        self.dist = (d * grid.resolution).astype(np.float32)
        self.grid, self.max_range = grid, float(max_range)
        self.free_cells = np.argwhere(p <= free)
        if len(self.free_cells) == 0:
            raise InvalidInputError("the map has no free cell to place particles in")

    def _cells(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Clipped row, column and an inside mask of world points ``x, y`` (any equal shapes)."""
        g = self.grid
        o = g.origin
        lx, ly = x - o.x, y - o.y
        co, so = np.cos(-o.theta), np.sin(-o.theta)
        col = np.floor((co * lx - so * ly) / g.resolution).astype(np.int64)
        row = np.floor((so * lx + co * ly) / g.resolution).astype(np.int64)
        h, w = g.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        return np.clip(row, 0, h - 1), np.clip(col, 0, w - 1), inside

    def uniform(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` states uniform over the free cells, any heading."""
        rc = self.free_cells[rng.integers(0, len(self.free_cells), n)]
        xy = (
            self.grid.cell_to_world(rc.astype(float))
            + rng.uniform(-0.5, 0.5, (n, 2)) * self.grid.resolution
        )
        return np.column_stack([xy, rng.uniform(-np.pi, np.pi, n)])


class LikelihoodFieldModel(_GridSensorModel):
    """Likelihood field of ``grid`` (cells with probability >= ``occupied`` are obstacles).

    Each beam end point scores ``z_hit N(d; 0, sigma_hit) + (1 - z_hit) / max_range`` with
    ``d`` its distance (m) to the nearest obstacle; end points off the map score the floor;
    no-return and longer-than-``max_range`` beams are not scored. With ``beam_skip = (dist,
    frac)`` (several states), beams whose end point is within ``dist`` m of an obstacle for
    fewer than ``frac`` of the states are not scored either (unless fewer than 30 % would be
    left): they hit something the map does not hold.
    """

    def __init__(
        self,
        grid: GridMap,
        *,
        sigma_hit: float = 0.1,
        z_hit: float = 0.9,
        max_range: float = 30.0,
        occupied: float = 0.65,
        free: float = 0.35,
        beam_skip: tuple[float, float] | None = None,
    ) -> None:
        super().__init__(grid, max_range=max_range, occupied=occupied, free=free)
        if beam_skip is not None:
            bs = tuple(float(v) for v in beam_skip)
            if len(bs) != 2 or not (bs[0] > 0 and 0 < bs[1] <= 1):
                raise InvalidInputError(
                    f"beam_skip must be (distance > 0 m, 0 < fraction <= 1), got {beam_skip!r}"
                )
        self.beam_skip = beam_skip
        z_rand = 1.0 - z_hit
        lik = z_hit * norm.pdf(self.dist, 0.0, sigma_hit) + z_rand / max_range
        self.log_lik = np.log(lik).astype(np.float32)
        self.floor = float(np.log(z_rand / max_range))

    def loglik(
        self, states: np.ndarray, ranges: np.ndarray, angles: np.ndarray
    ) -> tuple[np.ndarray, int]:
        """(M,) log-likelihood of one scan from each state ``(M, 3)``; beams scored.

        ``ranges``, ``angles`` (B,): m, rad in the laser frame.
        """
        ok = np.isfinite(ranges) & (ranges > 0.05) & (ranges < self.max_range)
        r, a = ranges[ok], angles[ok]
        px, py = r * np.cos(a), r * np.sin(a)
        c, s = np.cos(states[:, 2]), np.sin(states[:, 2])
        x = states[:, 0, None] + c[:, None] * px - s[:, None] * py
        y = states[:, 1, None] + s[:, None] * px + c[:, None] * py
        row, col, inside = self._cells(x, y)
        v = np.where(inside, self.log_lik[row, col], self.floor)
        if self.beam_skip is not None and len(states) > 1:
            # beams most particles cannot explain hit something the map does not hold
            # (people, moved chairs): skipped, unless that would drop most of the scan
            dist, frac = self.beam_skip
            near = np.where(inside, self.dist[row, col], np.inf) < dist
            keep = near.mean(axis=0) >= frac
            if keep.mean() >= 0.3:
                return v[:, keep].sum(axis=1), int(keep.sum())
        return v.sum(axis=1), int(ok.sum())


class BeamModel(_GridSensorModel):
    """Beam range-finder model (Probabilistic Robotics 6.3) on ``grid``.

    The expected range of each beam is ray-cast by sphere tracing on the distance field
    (each step advances by the distance to the nearest obstacle, at least half a cell;
    ``max_steps`` bounds it, rays that have not hit by then keep the range reached). A reading
    ``z`` scores ``z_hit N(z; z*, sigma_hit) + z_short lambda e^(-lambda z) [z < z*] +
    z_max [z >= max_range] + z_rand / max_range``; no-return readings count as max-range ones.
    """

    def __init__(
        self,
        grid: GridMap,
        *,
        sigma_hit: float = 0.2,
        lambda_short: float = 0.5,
        weights: tuple[float, float, float, float] = (0.75, 0.1, 0.05, 0.1),
        max_range: float = 30.0,
        max_steps: int = 64,
        occupied: float = 0.65,
        free: float = 0.35,
    ) -> None:
        super().__init__(grid, max_range=max_range, occupied=occupied, free=free)
        w = np.asarray(weights, float)
        if w.shape != (4,) or np.any(w < 0) or not np.isclose(w.sum(), 1.0):
            raise InvalidInputError(
                f"beam model weights (hit, short, max, rand) must be 4 values >= 0 summing to 1, "
                f"got {weights!r}"
            )
        self.weights, self.sigma_hit, self.lambda_short = w, float(sigma_hit), float(lambda_short)
        self.max_steps = int(max_steps)

    def expected_ranges(self, states: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """(M, B) ray-cast ranges (m, at most ``max_range``) of beams ``angles`` (B,) rad.

        From each state ``(M, 3)``.
        """
        phi = states[:, 2, None] + angles[None, :]
        dx, dy = np.cos(phi), np.sin(phi)
        x0, y0 = states[:, 0, None], states[:, 1, None]
        t = np.zeros(phi.shape)
        live = np.ones(phi.shape, bool)
        res = self.grid.resolution
        for _ in range(self.max_steps):
            row, col, inside = self._cells(x0 + t * dx, y0 + t * dy)
            d = self.dist[row, col]
            t[~inside] = self.max_range
            live &= inside & (d > 0.0) & (t < self.max_range)
            if not live.any():
                break
            t = np.where(live, t + np.maximum(d - res, 0.5 * res), t)
        return np.minimum(t, self.max_range)

    def loglik(
        self, states: np.ndarray, ranges: np.ndarray, angles: np.ndarray
    ) -> tuple[np.ndarray, int]:
        """(M,) log-likelihood of one scan (as :class:`LikelihoodFieldModel`); beams scored.

        Readings under 5 cm are dropped.
        """
        ranges = np.asarray(ranges, float)
        ok = ~(np.isfinite(ranges) & (ranges <= 0.05))
        z = np.where(np.isfinite(ranges[ok]), ranges[ok], self.max_range)
        is_max = z >= self.max_range
        zs = self.expected_ranges(states, angles[ok])
        w_hit, w_short, w_max, w_rand = self.weights
        lam = self.lambda_short
        p = w_hit * norm.pdf(z, zs, self.sigma_hit) * ~is_max
        short = (z < zs) & ~is_max
        p += w_short * np.where(
            short, lam * np.exp(-lam * z) / -np.expm1(-lam * np.maximum(zs, 1e-6)), 0.0
        )
        p += np.where(is_max, w_max, w_rand / self.max_range)
        return np.log(p).sum(axis=1), int(ok.sum())


#: sensor models of :func:`grid_mcl`
SENSOR_MODELS = {"likelihood-field": LikelihoodFieldModel, "beam": BeamModel}


@dataclass
class GridMclResult:
    """Per-scan estimate (weighted mean), covariance and particle count.

    Attributes
    ----------
    stamps : (N,)
    poses : (N, 3)
    covariances : (N, 3, 3)
    particles : (N,) int
    seconds : float
        Wall-clock time of the run.
    matched_increments : int
        Filter updates whose motion increment the scan-matched proposal corrected.
    """

    stamps: np.ndarray
    poses: np.ndarray
    covariances: np.ndarray
    particles: np.ndarray
    seconds: float = 0.0
    matched_increments: int = 0


def _bin_keys(states: np.ndarray, bin_xy: float, bin_th: float) -> np.ndarray:
    """One int64 key per particle's histogram bin (x, y, theta), ordered like the bin rows.

    For a 1-D ``np.unique``: a row-wise ``np.unique(axis=0)`` on 60,000 particles per update is
    several times slower.
    """
    b = np.floor(np.column_stack([states[:, :2] / bin_xy, states[:, 2] / bin_th])).astype(np.int64)
    b -= b.min(axis=0)
    span = b.max(axis=0) + 1
    return (b[:, 0] * span[1] + b[:, 1]) * span[2] + b[:, 2]


def _kld_count(
    states: np.ndarray, bin_xy: float, bin_th: float, eps: float, z: float, lo: int, hi: int
) -> int:
    """Fox's KLD bound on the particle count for the occupied histogram bins."""
    k = len(np.unique(_bin_keys(states, bin_xy, bin_th)))
    if k <= 1:
        return lo
    a = 2.0 / (9.0 * (k - 1))
    n = (k - 1) / (2 * eps) * (1 - a + np.sqrt(a) * z) ** 3
    return int(np.clip(np.ceil(n), lo, hi))


def grid_mcl(
    log: LaserLog,
    *,
    grid: GridMap,
    initial: np.ndarray | None = None,
    initial_sd: tuple[float, float] = (0.2, 0.1),
    n_particles: int = 1000,
    max_particles: int | None = None,
    kld: bool = True,
    augmented: bool = False,
    alphas: tuple[float, float, float, float] = (0.05, 0.01, 0.02, 0.05),
    sigma_hit: float | None = None,
    model: str = "likelihood-field",
    proposal: str = "odometry",
    beams: int = 30,
    update_distance: float = 0.05,
    update_angle: float = 0.05,
    temper: float | None = None,
    max_inject: float = 0.05,
    usable_range: float = 30.0,
    beam_skip: tuple[float, float] | None = (0.5, 0.3),
    refine_start: bool = True,
    seed: int | np.random.Generator = 0,
    progress: Callable[[int, int], None] | None = None,
) -> GridMclResult:
    """Localize every scan of ``log`` on ``grid`` from its odometry and scans.

    Parameters
    ----------
    log : LaserLog
        Scans and odometry (``odom_poses``), file order.
    grid : GridMap
        The occupancy map (map frame).
    initial : (3,), optional
        Start pose in the map frame (Gaussian with ``initial_sd`` = (m, rad)); None: global
        localization, ``max_particles`` uniform over free space (and ``augmented`` on).
    n_particles, max_particles : int
        KLD-sampling bounds (fixed ``n_particles`` with ``kld=False``); ``max_particles``
        defaults to 60000 for global localization (all placed uniformly at the start), 20000
        for tracking.
    sigma_hit : float, optional
        Likelihood-field spread in m (default 0.1 tracking, 0.15 global; the beam model's
        default 0.2).
    model : {"likelihood-field", "beam"}
        Sensor model (:class:`LikelihoodFieldModel`, :class:`BeamModel`).
    proposal : {"odometry", "scan-matched"}
        Motion increments from odometry, or (tracking only) odometry corrected by a
        correlative match of the scan in the map from the last estimate (±0.15 m / ±0.1 rad,
        widened to ±0.8 m / ±0.4 rad when the best pose lies on the window's edge); an
        increment the match cannot confirm stays odometry's.
    alphas : 4 floats
        Odometry noise (rot from rot, rot from trans, trans from trans, trans from rot).
    beams : int
        Beams per scan used in the sensor model (evenly spread).
    update_distance, update_angle : float
        The filter updates after this much odometric motion (m, rad); other scans get the
        prediction.
    temper : float, optional
        Exponent on the scan likelihood (beams are not independent; < 1 keeps a multi-modal
        cloud alive longer). Default 1 for tracking, 0.15 for global localization.
    max_inject : float
        Largest fraction of particles replaced by uniform ones per update (augmented MCL).
    usable_range : float
        m; longer readings are not scored (the map rarely holds walls that far).
    beam_skip : (float, float) or None
        Likelihood field only: (distance m, fraction) — a beam whose end point lies within
        ``distance`` of an obstacle for fewer than ``fraction`` of the particles hit something
        the map does not hold (people, moved chairs) and is not scored, unless that would
        leave fewer than 30 % of the beams (AMCL's beam skipping); None scores every beam.
    refine_start : bool
        Global localization: the uniform start particles first climb the first scan's
        likelihood field (3 Gauss-Newton steps), so the true pose's basin is populated.
    progress : callable, optional
        ``progress(done, total)`` every 100 scans.
    """
    t_start = time.perf_counter()
    rng = make_rng(seed)
    glob = initial is None
    if max_particles is None:
        max_particles = 60000 if glob else 20000
    if sigma_hit is None and model == "likelihood-field":
        sigma_hit = 0.15 if glob else 0.1
    if not 1 <= n_particles <= max_particles <= 10**6:
        raise InvalidInputError(
            f"need 1 <= n_particles <= max_particles <= 1e6, got {n_particles}, {max_particles}"
        )
    if proposal not in ("odometry", "scan-matched"):
        raise InvalidInputError(
            f"proposal: expected 'odometry' or 'scan-matched', got {proposal!r}"
        )
    if model not in SENSOR_MODELS:
        raise InvalidInputError(f"model: expected one of {', '.join(SENSOR_MODELS)}, got {model!r}")
    kw = {} if sigma_hit is None else {"sigma_hit": sigma_hit}
    if model == "likelihood-field":
        kw["beam_skip"] = beam_skip
    sensor = SENSOR_MODELS[model](grid, max_range=min(log.max_range, usable_range), **kw)
    n = len(log)
    if initial is None:
        states = sensor.uniform(max_particles, rng)
        augmented = True
        temper = 0.15 if temper is None else temper
    else:
        x0 = np.asarray(initial, float)
        if x0.shape != (3,) or not np.all(np.isfinite(x0)):
            raise InvalidInputError(f"initial must be a finite (3,) pose, got {initial!r}")
        states = x0 + rng.normal(0, 1, (n_particles, 3)) * [
            initial_sd[0],
            initial_sd[0],
            initial_sd[1],
        ]
    temper = 1.0 if temper is None else float(temper)
    lw = np.zeros(len(states))
    odo = log.odom_poses
    sel = np.linspace(0, log.ranges.shape[1] - 1, beams).astype(int)
    w_slow = w_fast = 0.0
    out_p, out_c, out_n = np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros(n, int)
    matcher = _MapMatcher(grid, log) if proposal == "scan-matched" and not glob else None
    n_matched = 0
    est = np.zeros(3)  # the estimate at the last update (set at i == 0)
    last = 0
    for i in range(n):
        if progress is not None and i % 100 == 0:
            progress(i, n)
        if i > 0:
            d = relative(odo[last], odo[i])
            trans = float(np.hypot(d[0], d[1]))
            moved = trans >= update_distance or abs(d[2]) >= update_angle
        else:
            moved, trans, d = True, 0.0, np.zeros(3)
        if i > 0 and moved and matcher is not None:
            d, ok = matcher(est, d, i)
            n_matched += ok
            trans = float(np.hypot(d[0], d[1]))
        if i == 0 and glob and refine_start:
            states = _climb(states, grid, log, i)
        if i > 0 and moved:
            states = _sample_motion(states, d, trans, alphas, rng)
            last = i
            ll, used = sensor.loglik(states, log.ranges[i, sel].astype(float), log.angles[sel])
            if used >= 5:
                lw = lw + temper * ll
                mean_lik = float(np.exp(np.mean(ll) / used))  # per beam: comparable across scans
                if augmented:
                    w_slow += 0.001 * (mean_lik - w_slow) if w_slow else mean_lik
                    w_fast += 0.1 * (mean_lik - w_fast) if w_fast else mean_lik
                lw -= lw.max()
                w = np.exp(lw)
                w /= w.sum()
                inject = max(0.0, 1.0 - w_fast / w_slow) if augmented and w_slow > 0 else None
                states, lw = _resample(
                    states, lw, w, kld, n_particles, max_particles, inject, max_inject, sensor, rng
                )
        # the estimate: weighted mean (circular for theta) and covariance
        if moved or i == 0:
            est, cov = _estimate(states, lw)
        out_p[i] = est
        out_c[i] = cov
        out_n[i] = len(states)
        if not moved and i > 0:  # between updates: the estimate moves by odometry
            out_p[i] = compose(est, relative(odo[last], odo[i]))
    if progress is not None:
        progress(n, n)
    return GridMclResult(
        log.stamps.copy(),
        out_p,
        out_c,
        out_n,
        seconds=time.perf_counter() - t_start,
        matched_increments=n_matched,
    )


class GridMcl:
    """Online MCL on an occupancy grid, one step at a time (a robot's control loop).

    The same filter as :func:`grid_mcl` (odometry motion model, likelihood field with beam
    skipping, KLD-sampling, low-variance resampling), driven by the caller: :meth:`predict`
    with each odometry increment, :meth:`update` with a scan (``beams`` of it, evenly
    spread), :meth:`estimate` for the pose.
    ``initial (3,)`` m, m, rad with spread ``initial_sd`` (m, rad); ``max_range`` m.
    """

    def __init__(
        self,
        grid: GridMap,
        *,
        initial: np.ndarray,
        max_range: float,
        initial_sd: tuple[float, float] = (0.2, 0.1),
        n_particles: int = 500,
        max_particles: int = 5000,
        kld: bool = True,
        alphas: tuple[float, float, float, float] = (0.05, 0.01, 0.02, 0.05),
        sigma_hit: float = 0.1,
        beam_skip: tuple[float, float] | None = (0.5, 0.3),
        temper: float = 1.0,
        beams: int = 30,
        seed: int | np.random.Generator = 0,
    ) -> None:
        x0 = np.asarray(initial, float)
        if x0.shape != (3,) or not np.all(np.isfinite(x0)):
            raise InvalidInputError(f"initial must be a finite (3,) pose, got {initial!r}")
        if not 1 <= n_particles <= max_particles <= 10**6:
            raise InvalidInputError(
                f"need 1 <= n_particles <= max_particles <= 1e6, got {n_particles}, {max_particles}"
            )
        self.rng = make_rng(seed)
        self.sensor = LikelihoodFieldModel(
            grid, max_range=max_range, sigma_hit=sigma_hit, beam_skip=beam_skip
        )
        sd = np.array([initial_sd[0], initial_sd[0], initial_sd[1]])
        self.states = x0 + self.rng.normal(0, 1, (n_particles, 3)) * sd
        self.lw = np.zeros(n_particles)
        self.alphas = alphas
        self.kld, self.n_particles, self.max_particles = kld, n_particles, max_particles
        self.temper = float(temper)
        self.beams = int(beams)
        self.updates = 0
        self.pending = np.zeros(3)

    def predict(self, d: np.ndarray) -> None:
        """Add the odometry increment ``d (3,)`` (robot frame) to the motion since the last update.

        The particles move (with noise) at the next :meth:`update`.

        Sampling tiny increments one by one would blow up the odometry model's rotation noise
        (the direction of a 2 mm creep is arbitrary), so motion is applied in update-sized
        pieces, as AMCL does.
        """
        self.pending = compose(self.pending, np.asarray(d, float))

    @property
    def moved(self) -> float:
        """Odometric motion since the last update: translation m + rotation rad."""
        return float(np.hypot(self.pending[0], self.pending[1]) + abs(self.pending[2]))

    def update(self, ranges: np.ndarray, angles: np.ndarray) -> Status:
        """Weight by one scan (``ranges``, ``angles`` (B,) m, rad, laser frame) and resample.

        Returns ``skipped_nonfinite`` (nothing changed) when fewer than 5 beams are usable.
        """
        d = self.pending
        if np.any(d != 0):
            self.states = _sample_motion(
                self.states, d, float(np.hypot(d[0], d[1])), self.alphas, self.rng, creep=0.01
            )
            self.pending = np.zeros(3)
        ranges, angles = np.asarray(ranges, float), np.asarray(angles, float)
        if len(ranges) > self.beams:  # evenly spread beams: neighbours are not independent
            sel = np.linspace(0, len(ranges) - 1, self.beams).astype(int)
            ranges, angles = ranges[sel], angles[sel]
        ll, used = self.sensor.loglik(self.states, ranges, angles)
        if used < 5:
            return Status.SKIPPED_NONFINITE
        self.lw = self.lw + self.temper * ll
        self.lw -= self.lw.max()
        w = np.exp(self.lw)
        w /= w.sum()
        self.states, self.lw = _resample(
            self.states,
            self.lw,
            w,
            self.kld,
            self.n_particles,
            self.max_particles,
            None,
            0.0,
            self.sensor,
            self.rng,
        )
        self.updates += 1
        return Status.OK

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose ``(3,)`` and covariance ``(3, 3)`` of the dominant mode.

        The pose is moved by the odometry since the last update.
        """
        est, cov = _estimate(self.states, self.lw)
        return compose(est, self.pending), cov


def _sample_motion(
    states: np.ndarray,
    d: np.ndarray,
    trans: float,
    alphas: tuple[float, float, float, float],
    rng: np.random.Generator,
    creep: float = 0.0,
) -> np.ndarray:
    """sample_motion_model_odometry for the relative increment ``d (3,)`` (Thrun et al.)."""
    a1, a2, a3, a4 = alphas
    rot1 = float(np.arctan2(d[1], d[0])) if trans > 1e-3 else 0.0
    rot2 = float(wrap_angle(d[2] - rot1))
    # the noise of rot1 / rot2; below ``creep`` m the direction of travel is itself noise (a
    # turn on the spot creeps a few mm any way), so the rotation noise follows the heading
    # change alone instead of an arbitrary rot1 of up to pi
    n1, n2 = (0.0, abs(float(d[2]))) if trans < creep else (rot1, rot2)
    m = len(states)
    r1 = rot1 + rng.normal(0, np.sqrt(a1 * n1**2 + a2 * trans**2), m)
    tr = trans + rng.normal(0, np.sqrt(a3 * trans**2 + a4 * (n1**2 + n2**2)), m)
    r2 = rot2 + rng.normal(0, np.sqrt(a1 * n2**2 + a2 * trans**2), m)
    h = states[:, 2] + r1
    return np.column_stack(
        [states[:, 0] + tr * np.cos(h), states[:, 1] + tr * np.sin(h), wrap_angle(h + r2)]
    )


def _resample(
    states: np.ndarray,
    lw: np.ndarray,
    w: np.ndarray,
    kld: bool,
    n_particles: int,
    max_particles: int,
    inject: float | None,
    max_inject: float,
    sensor: _GridSensorModel,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Low-variance resampling to the KLD count when the ESS drops below half.

    Also when the count changes; with ``inject`` (augmented MCL) that fraction, capped, is
    replaced by uniform particles.
    """
    target = (
        _kld_count(states, 0.5, np.radians(10), 0.05, 2.326, n_particles, max_particles)
        if kld
        else len(states)
    )
    if 1.0 / np.sum(w**2) < 0.5 * len(states) or target != len(states):
        u = (rng.random() + np.arange(target)) / target
        idx = np.minimum(np.searchsorted(np.cumsum(w), u), len(w) - 1)
        states = states[idx]
        if inject is not None:
            k = rng.random(target) < min(inject, max_inject)
            if k.any():
                states[k] = sensor.uniform(int(k.sum()), rng)
        lw = np.zeros(len(states))
    return states, lw


class _MapMatcher:
    """The scan-matched proposal: odometry increments corrected against the map."""

    def __init__(self, grid: GridMap, log: LaserLog, occupied: float = 0.65) -> None:
        occ = np.argwhere(grid.probability() >= occupied)
        self.field = LikelihoodField(
            grid.cell_to_world(occ.astype(float)), resolution=grid.resolution, sigma=0.05
        )
        self.log = log
        self.step = max(1, log.ranges.shape[1] // 180)

    def __call__(self, est: np.ndarray, d: np.ndarray, i: int) -> tuple[np.ndarray, bool]:
        log = self.log
        p = scan_points_local(log.ranges[i], log.angles, log.max_range, step=self.step)
        if len(p) < 20:
            return d, False
        prior = compose(est, d)
        m = correlative_match(self.field, p, prior, window_xy=0.15, window_theta=0.1, min_score=0.3)
        if m.status != Status.OK and m.score >= 0.3:
            m = correlative_match(
                self.field, p, prior, window_xy=0.8, window_theta=0.4, min_score=0.3
            )
        if m.status != Status.OK:
            return d, False
        return relative(est, m.pose), True


def _climb(states: np.ndarray, grid: GridMap, log: LaserLog, i: int) -> np.ndarray:
    """``states`` after 3 Gauss-Newton steps up scan ``i``'s likelihood field (sigma 0.15 m).

    Global localization's uniform start: a particle within ~0.3 m / 10 deg of the true pose
    reaches it, so the true pose's basin is held even where the start cloud is sparse.
    """
    pts = scan_points_local(
        log.ranges[i], log.angles, log.max_range, step=max(1, log.ranges.shape[1] // 40)
    )
    if len(pts) < 10:
        return states
    occ = np.argwhere(grid.probability() >= 0.65)
    field = LikelihoodField(
        grid.cell_to_world(occ.astype(float)), resolution=grid.resolution, sigma=0.15
    )
    out = np.empty_like(states)
    for a in range(0, len(states), 10000):  # bounded memory: (chunk, points, 3) Jacobians
        out[a : a + 10000] = field.refine_many(pts, states[a : a + 10000], iterations=3)[0]
    return out


def _estimate(states: np.ndarray, lw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and covariance of the dominant mode.

    The particles within 1 m / 0.5 rad of the heaviest 0.5 m x 10 deg bin (a plain mean is
    dragged by a multi-modal cloud and by freshly injected particles).
    """
    w = np.exp(lw - lw.max())
    w /= w.sum()
    _, inv = np.unique(_bin_keys(states, 0.5, np.radians(10)), return_inverse=True)
    mass = np.bincount(inv.ravel(), weights=w)
    top = inv.ravel() == int(np.argmax(mass))
    c = states[top][np.argmax(w[top])]
    near = (np.hypot(states[:, 0] - c[0], states[:, 1] - c[1]) < 1.0) & (
        np.abs(wrap_angle(states[:, 2] - c[2])) < 0.5
    )
    wn = w[near] / w[near].sum()
    sn = states[near]
    mx, my = wn @ sn[:, 0], wn @ sn[:, 1]
    mt = float(np.arctan2(wn @ np.sin(sn[:, 2]), wn @ np.cos(sn[:, 2])))
    dev = np.column_stack([sn[:, 0] - mx, sn[:, 1] - my, wrap_angle(sn[:, 2] - mt)])
    return np.array([mx, my, mt]), (dev * wn[:, None]).T @ dev
