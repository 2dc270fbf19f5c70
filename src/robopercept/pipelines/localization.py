"""Laser localization pipeline: a CARMEN log on an occupancy map -> poses, errors, report.

``robopercept localize LOG --map map.yaml [--global]``: Monte Carlo localization
(:func:`robopercept.slam.grid_mcl.grid_mcl`) of every scan of the log from its odometry and
scans. Errors are scored against a reference log with the true (e.g. corrected) poses of the
same scans, or against the simulator's truth for the default input (a simulated ``office``
run localized on the map built from its true poses).

Outputs: ``trajectory.tum``, ``metrics.json``, ``localization.png`` (map, estimate,
reference), ``error.png`` (position error, particle count and NEES over time) and
``report.html``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_bytes
from robopercept.core.errors import InvalidInputError
from robopercept.geometry.angles import wrap_angle
from robopercept.io.carmen import match_scans, read_carmen
from robopercept.io.tum import write_tum
from robopercept.mapping.occupancy import load_map_server, occupancy_grid
from robopercept.pipelines._common import (
    PipelineRun,
    Progress,
    laser_input,
    run_meta,
    stage_progress,
    staged,
    write_metrics,
)
from robopercept.slam.grid_mcl import SENSOR_MODELS, GridMclResult, grid_mcl
from robopercept.types import GridMap, Trajectory
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["localization_errors", "run_localization"]

#: position error (m) under which a global localization counts as converged
CONVERGED_M = 0.3


def localization_errors(
    res: GridMclResult,
    truth: np.ndarray,
    *,
    valid: np.ndarray | None = None,
    settle_s: float = 10.0,
    converged_m: float = CONVERGED_M,
) -> dict[str, float]:
    """Position / heading errors of ``res`` against ``truth`` (N, 3) poses of the same scans.

    ``valid`` (N,) marks the scans that have a reference (default: finite ``truth``).
    Convergence is the first time after which the position error stays under
    ``converged_m`` (``converged`` 0 if it never does); the RMS, maximum and NEES are over
    the scans ``settle_s`` s of log time after it. ``nees_*``: the normalised estimation
    error squared of the reported (x, y) covariance (2 for a consistent filter).
    """
    valid = np.isfinite(truth[:, 0]) if valid is None else np.asarray(valid, bool)
    if not valid.any():
        raise InvalidInputError("no scan of the log has a reference pose to score against")
    t = res.stamps[valid] - res.stamps[0]
    d = res.poses[valid, :2] - truth[valid, :2]
    err = np.hypot(d[:, 0], d[:, 1])
    herr = np.abs(wrap_angle(res.poses[valid, 2] - truth[valid, 2]))
    bad = np.flatnonzero(err >= converged_m)
    after = int(bad[-1]) + 1 if bad.size else 0
    converged = after < len(err)
    t_conv = float(t[after]) if converged else float("nan")
    keep = t >= (t_conv + settle_s if converged else np.inf)
    cov = res.covariances[valid][:, :2, :2] + 1e-6 * np.eye(2)
    nees = np.einsum("ni,nij,nj->n", d, np.linalg.inv(cov), d)
    out = {
        "scans_scored": int(valid.sum()),
        "converged": int(converged),
        "convergence_s": t_conv,
        "position_rmse_m": float(np.sqrt(np.mean(err[keep] ** 2))) if keep.any() else np.nan,
        "position_max_m": float(err[keep].max()) if keep.any() else np.nan,
        "heading_rmse_deg": float(np.degrees(np.sqrt(np.mean(herr[keep] ** 2))))
        if keep.any()
        else np.nan,
        "nees_median": float(np.median(nees[keep])) if keep.any() else np.nan,
        "nees_mean": float(np.mean(nees[keep])) if keep.any() else np.nan,
    }
    return out


def _parse_initial(initial: str | tuple[float, ...] | None) -> np.ndarray | None:
    if initial is None:
        return None
    vals = initial.split(",") if isinstance(initial, str) else list(initial)
    try:
        x = np.array([float(v) for v in vals])
    except ValueError:
        raise InvalidInputError(
            f"initial: expected x,y,theta (m, m, rad), got {initial!r}"
        ) from None
    if x.shape != (3,) or not np.all(np.isfinite(x)):
        raise InvalidInputError(f"initial: expected x,y,theta (m, m, rad), got {initial!r}")
    return x


@staged("map_path", "reference")
def run_localization(
    source: str | Path | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    map_path: str | Path | None = None,
    global_localization: bool = False,
    initial: str | tuple[float, float, float] | None = None,
    reference: str | Path | None = None,
    model: str = "likelihood-field",
    particles: int = 1000,
    proposal: str = "odometry",
    max_beam_range: float = 30.0,
    steps: int = 900,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
) -> PipelineRun[GridMclResult]:
    """Localize every scan of a laser log on an occupancy map.

    Parameters
    ----------
    source : path, optional
        A CARMEN log, a ROS bag (``scan_topic`` LaserScan + ``odom_topic`` Odometry), or a
        simulated robot run (``robopercept sim`` folder: scored against
        its truth); None simulates the ``office`` for ``steps`` steps. A simulated run is
        localized on the map built from its true poses unless ``map_path`` is given.
    map_path : path
        A ROS map_server ``map.yaml`` (what ``robopercept map`` writes); needed with a log.
    global_localization : bool
        Start from a uniform prior over the map's free space (augmented MCL) instead of
        ``initial``.
    initial : "x,y,theta" or 3 floats, optional
        Start pose in the map frame (m, m, rad). Default: with a ``reference``, the reference
        pose of the first scan it holds (the filter starts there); else the log's first pose
        (the frame of a map built from this log).
    reference : path, optional
        A log with the reference poses of the same scans (matched by their ranges, e.g. the
        corrected log of a raw one): errors and NEES are scored against it.
    model : {"likelihood-field", "beam"}
        MCL sensor model.
    particles : int
        Least particle count of KLD-sampling (tracking).
    proposal : {"odometry", "scan-matched"}
        Tracking's motion increments: odometry, or odometry corrected by a correlative match
        of each scan in the map (slower; carries the filter through odometry faults).
    max_beam_range : float
        m; longer readings are not scored.
    """
    if model not in SENSOR_MODELS:
        raise InvalidInputError(f"model: expected one of {', '.join(SENSOR_MODELS)}, got {model!r}")
    if proposal not in ("odometry", "scan-matched"):
        raise InvalidInputError(
            f"proposal: expected 'odometry' or 'scan-matched', got {proposal!r}"
        )
    out = Path(out)
    x0 = _parse_initial(initial)
    truth, valid, ref_name = None, None, None
    src = None if source is None else Path(source)
    from robopercept.io.rosbag import is_bag

    if src is None or (src.is_dir() and not is_bag(src)):
        if src is None:
            from robopercept.sim.run import SimConfig, simulate

            simulate(
                "office",
                out / "sim",
                steps=steps,
                seed=seed,
                config=SimConfig(image_every=0, pinhole=False),
            )
        log = laser_input(src, out)
        truth = log.laser_poses.copy()
        ref_name = "simulator truth"
        log.laser_poses = log.odom_poses.copy()  # the filter sees odometry only
        if map_path is None:
            grid = occupancy_grid(truth, log.ranges, log.angles, max_range=log.max_range)
        first = truth[0]
    else:
        if map_path is None:
            raise InvalidInputError("localize: a log needs its map (--map map.yaml)")
        log = laser_input(src, out, scan_topic, odom_topic, what="localize")
        first = log.laser_poses[0]
        if reference is not None:
            ref = read_carmen(Path(reference))
            idx = match_scans(ref, log)
            if (idx >= 0).sum() == 0:
                raise InvalidInputError(
                    f"reference {reference}: none of its scans is in {src} (scans are matched "
                    "by their ranges)"
                )
            truth = np.full((len(log), 3), np.nan)
            truth[idx[idx >= 0]] = ref.laser_poses[idx >= 0]
            ref_name = str(reference)
            if x0 is None and not global_localization:
                # no start pose given: start at the first scan the reference holds, there
                s0 = int(np.flatnonzero(np.isfinite(truth[:, 0]))[0])
                log, truth = log.subset(slice(s0, None)), truth[s0:]
                first = truth[0]
            valid = np.isfinite(truth[:, 0])
    if map_path is not None:
        grid = load_map_server(map_path)
    if x0 is None and not global_localization:
        x0 = first
    if progress:
        progress("localize", 0, len(log))
    res = grid_mcl(
        log,
        grid=grid,
        initial=None if global_localization else x0,
        n_particles=particles,
        model=model,
        proposal=proposal,
        usable_range=max_beam_range,
        seed=seed,
        progress=stage_progress(progress, "localize"),
    )
    duration = float(np.ptp(log.stamps)) if len(log) > 1 else 0.0
    metrics: dict[str, float] = {
        "scans": len(log),
        "scans_skipped": log.skipped,
        "particles_mean": float(res.particles.mean()),
        "particles_max": int(res.particles.max()),
        "seconds": res.seconds,
        "realtime_factor": duration / max(res.seconds, 1e-9),
        "position_sd_median_m": float(
            np.median(np.sqrt(np.trace(res.covariances[:, :2, :2], axis1=1, axis2=2)))
        ),
    }
    if truth is not None:
        metrics.update(localization_errors(res, truth, valid=valid))
    files = {
        "trajectory": write_tum(
            out / "trajectory.tum",
            Trajectory(np.sort(res.stamps), res.poses[np.argsort(res.stamps, kind="stable")]),
        )
    }
    meta = run_meta(
        "localize",
        log=str(source) if source is not None else f"simulated office, {steps} steps",
        map=str(map_path) if map_path is not None else "built from the simulator's true poses",
        reference=ref_name,
        global_localization=global_localization,
        initial=None if global_localization else [float(v) for v in x0],
        model=model,
        proposal=proposal,
        max_beam_range=max_beam_range,
        matched_increments=res.matched_increments,
        seed=seed,
        log_problems=log.problems,
    )
    files["metrics"] = write_metrics(out / "metrics.json", metrics, meta)
    figs = {"localization.png": _map_figure(grid, res, truth)}
    figs["error.png"] = _error_figure(res, truth, valid)
    for name, png in figs.items():
        files[name] = atomic_write_bytes(out / name, png)
    report = Report(
        "robopercept localize", meta={"model": model, "version": meta["robopercept_version"]}
    )
    kind = "global localization (uniform prior)" if global_localization else "tracking"
    s = report.section(f"Laser localization: MCL, {model} model, {kind}")
    txt = f"{len(log)} scans, {metrics['particles_mean']:.0f} particles on average"
    if "position_rmse_m" in metrics:
        txt += (
            f"; position error {metrics['position_rmse_m']:.3f} m RMS after convergence "
            f"against {ref_name}"
        )
    s.text(txt + ".")
    if log.problems:
        s.table([[p] for p in log.problems], ["skipped log lines"])
    s.table(metrics)
    for name, png in figs.items():
        s.figure(png, name.removesuffix(".png"))
    files["report"] = report.write(out / "report.html")
    return PipelineRun(out, metrics, files["report"], files, res, report, meta=meta, truth=truth)


def _map_figure(grid: GridMap, res: GridMclResult, truth: np.ndarray | None) -> bytes:
    fig, ax = new_figure(size=(7.0, 7.0))
    h, w = grid.shape
    o = grid.origin
    ext = (o.x, o.x + w * grid.resolution, o.y, o.y + h * grid.resolution)
    ax.imshow(1 - grid.probability(), cmap="gray", origin="lower", extent=ext, vmin=0, vmax=1)
    if truth is not None:
        ax.plot(truth[:, 0], truth[:, 1], lw=0.8, color="tab:green", label="reference")
    ax.plot(res.poses[:, 0], res.poses[:, 1], lw=0.6, color="tab:blue", label="MCL")
    ax.set_aspect("equal")
    ax.legend(loc="upper right")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return save_figure(fig)


def _error_figure(res: GridMclResult, truth: np.ndarray | None, valid: np.ndarray | None) -> bytes:
    fig, ax = new_figure(2, 1, size=(8.0, 5.0))
    t = res.stamps - res.stamps[0]
    if truth is not None:
        m = np.isfinite(truth[:, 0]) if valid is None else valid
        err = np.hypot(*(res.poses[m, :2] - truth[m, :2]).T)
        ax[0].semilogy(t[m], np.maximum(err, 1e-3), lw=0.7, label="position error")
    sd = np.sqrt(np.trace(res.covariances[:, :2, :2], axis1=1, axis2=2))
    ax[0].semilogy(t, np.maximum(sd, 1e-3), lw=0.7, color="tab:orange", label="reported sd")
    ax[0].set_ylabel("m")
    ax[0].legend(loc="upper right")
    ax[1].plot(t, res.particles, lw=0.8, color="tab:purple")
    ax[1].set_ylabel("particles (KLD)")
    ax[1].set_xlabel("log time [s]")
    return save_figure(fig)
