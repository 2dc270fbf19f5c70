"""Laser mapping pipeline: a CARMEN log -> poses, occupancy map, relation errors, report.

The default input is a simulated office laser run.

Outputs: ``map.pgm`` + ``map.yaml`` (ROS map_server), ``trajectory.tum``, ``graph.g2o``,
``metrics.json`` (relation errors when a relations file is beside the log or given), plots
(map with trajectory, error per relation) and ``report.html``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.atomic import atomic_write_bytes
from robopercept.core.errors import InvalidInputError
from robopercept.eval.maps import compare_maps
from robopercept.eval.relations import relation_errors
from robopercept.eval.trajectory import umeyama
from robopercept.io.carmen import LaserLog
from robopercept.io.posegraph import write_g2o
from robopercept.io.relations import read_relations
from robopercept.io.tum import write_tum
from robopercept.mapping.occupancy import integrate_scans, occupancy_grid, save_map_server
from robopercept.pipelines._common import (
    PipelineRun,
    Progress,
    read_laser_log,
    run_meta,
    stage_progress,
    staged,
    write_metrics,
)
from robopercept.slam.laser_slam import LaserSlamResult, laser_slam
from robopercept.slam.rbpf import rbpf_slam
from robopercept.types import GridMap, Trajectory
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["METHODS", "find_relations", "run_mapping"]

#: mapping methods of ``robopercept map``
METHODS = ("graph", "rbpf", "scan-matching", "given-poses")


def find_relations(log_path: Path) -> Path | None:
    """The benchmark's ``.relations`` file beside a log, or None.

    ``intel-raw.log.gz`` -> ``intel.relations``.
    """
    name = log_path.name
    for suffix in (".gz", ".log", ".clf"):
        name = name.removesuffix(suffix)
    for cand in (name, name.removesuffix("-raw"), name.removesuffix("-corrected")):
        p = log_path.with_name(cand + ".relations")
        if p.is_file():
            return p
    return None


def _align(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Poses ``a`` rigidly aligned to ``b`` (x, y by Umeyama; theta rotated alike)."""
    rot, t, _ = umeyama(a[:, :2], b[:, :2])
    th = float(np.arctan2(rot[1, 0], rot[0, 0]))
    out = np.column_stack([a[:, :2] @ rot.T + t, a[:, 2] + th])
    return out, th


def map_agreement(
    log: LaserLog, poses: np.ndarray, reference: np.ndarray, *, resolution: float = 0.05
) -> dict[str, float]:
    """Occupied-cell agreement of the maps from ``poses`` and from ``reference`` poses.

    Both maps are built from ``log``'s scans on one grid, after a rigid alignment of
    ``poses`` to ``reference`` (:func:`robopercept.eval.maps.compare_maps`, one-cell
    tolerance).
    """
    aligned, _ = _align(poses, reference)
    ref = occupancy_grid(
        reference, log.ranges, log.angles, max_range=log.max_range, resolution=resolution
    )
    est = GridMap(ref.origin, resolution, log_odds=np.zeros(ref.shape))
    integrate_scans(est, aligned, log.ranges, log.angles, max_range=log.max_range)
    return compare_maps(est, ref, threshold=0.65, tolerance=1)


@staged("relations")
def run_mapping(
    source: str | Path | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    method: str = "graph",
    relations: str | Path | None = None,
    resolution: float = 0.05,
    beam_range: float = 20.0,
    steps: int = 900,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
) -> PipelineRun[LaserSlamResult | None]:
    """Build a map and the trajectory from a laser log.

    Parameters
    ----------
    source : path, optional
        A CARMEN log (``FLASER``/``ROBOTLASER1`` + ``ODOM``, plain or gzip) or a ROS bag
        (``scan_topic`` LaserScan + ``odom_topic`` Odometry); None simulates the ``office`` for
        ``steps`` steps (truth known).
    method : {"graph", "rbpf", "scan-matching", "given-poses"}
        Pose-graph SLAM with loop closure, a grid Rao-Blackwellized particle filter
        (GMapping-style, 30 particles; ``seed`` draws its noise), scan matching alone, or the
        poses in the log.
    relations : path, optional
        Benchmark relations to score against (default: a ``.relations`` beside the log).
    resolution : float
        Map cell size in m.
    beam_range : float
        m; the map uses each beam up to this length (a no-return beam clears that far; walls
        further away are not marked). Long corridors (fr079) want ~50.
    """
    if method not in METHODS:
        raise InvalidInputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if not (np.isfinite(resolution) and 0.005 <= resolution <= 1.0):
        raise InvalidInputError(f"resolution must be in [0.005, 1] m, got {resolution!r}")
    if not (np.isfinite(beam_range) and 0.1 <= beam_range <= 1000.0):
        raise InvalidInputError(f"beam_range must be in [0.1, 1000] m, got {beam_range!r}")
    out = Path(out)
    truth = None
    if source is None:
        from robopercept.io.datasets.simulated import laserlog_from_simulated
        from robopercept.sim.run import SimConfig, simulate

        simulate(
            "office",
            out / "sim",
            steps=steps,
            seed=seed,
            config=SimConfig(image_every=0, pinhole=False),
        )
        log = laserlog_from_simulated(out / "sim")
        truth = log.laser_poses.copy()
        log.laser_poses = log.odom_poses.copy()  # the estimator sees odometry only
    else:
        src = Path(source)
        log = read_laser_log(src, "map", scan_topic, odom_topic)
        if relations is None:
            relations = find_relations(src)
    if method == "given-poses":
        res = None
        poses = log.laser_poses
    else:
        res = (
            rbpf_slam(log, seed=seed, progress=stage_progress(progress, method))
            if method == "rbpf"
            else laser_slam(log, method=method, progress=stage_progress(progress, method))
        )
        poses = res.poses
    if progress:
        progress("map", 0, 1)
    grid = occupancy_grid(
        poses,
        log.ranges,
        log.angles,
        max_range=log.max_range,
        resolution=resolution,
        clear_range=beam_range,
    )
    metrics: dict[str, float] = {
        "scans": len(log),
        "scans_skipped": log.skipped,
        "map_cells": int(grid.shape[0] * grid.shape[1]),
    }
    if res is not None:
        metrics.update(
            nodes=len(res.nodes),
            loop_closures=res.loop_closures,
            loop_candidates=res.loop_candidates,
            matches_questionable=res.matches_questionable,
            seconds=res.seconds,
            realtime_factor=float(np.ptp(log.stamps)) / max(res.seconds, 1e-9),
            **{k: v for k, v in res.meta.items() if k == "resamples"},
        )
    rel_err = None
    if relations is not None:
        rel = read_relations(relations)
        rel_err = relation_errors(log.stamps, poses, rel)
        metrics.update({f"relation_{k}": v for k, v in rel_err.summary().items()})
    if truth is not None:
        aligned, _ = _align(poses, truth)
        err = np.hypot(*(aligned[:, :2] - truth[:, :2]).T)
        metrics["ate_rmse_m"] = float(np.sqrt(np.mean(err**2)))
        metrics.update(
            {
                f"map_{k}": v
                for k, v in map_agreement(log, poses, truth, resolution=resolution).items()
                if k.startswith("occupied")
            }
        )
    files = {}
    pgm, yml = save_map_server(grid, out / "map.yaml")
    files.update(map_pgm=pgm, map_yaml=yml)
    files["trajectory"] = write_tum(
        out / "trajectory.tum",
        Trajectory(np.sort(log.stamps), poses[np.argsort(log.stamps, kind="stable")]),
    )
    if res is not None:
        files["graph"] = write_g2o(out / "graph.g2o", res.graph)
    meta = run_meta(
        "map",
        log=str(source) if source is not None else f"simulated office, {steps} steps",
        method=method,
        relations=str(relations) if relations is not None else None,
        resolution_m=resolution,
        beam_range_m=beam_range,
        seed=seed,
        log_problems=log.problems,
    )
    files["metrics"] = write_metrics(out / "metrics.json", metrics, meta)
    figs = {"map.png": _map_figure(grid, poses, res)}
    if rel_err is not None and rel_err.trans.size:
        figs["relation_errors.png"] = _relation_figure(rel_err)
    for name, png in figs.items():
        files[name] = atomic_write_bytes(out / name, png)
    report = Report(
        "robopercept map", meta={"method": method, "version": meta["robopercept_version"]}
    )
    s = report.section(f"Laser mapping: {method}")
    txt = f"{len(log)} scans"
    if "relation_trans_mean_m" in metrics:
        txt += (
            f"; relation error {metrics['relation_trans_mean_m']:.4f} ± {metrics['relation_trans_std_m']:.4f} m, "
            f"{metrics['relation_rot_mean_deg']:.3f} ± {metrics['relation_rot_std_deg']:.3f} deg on "
            f"{metrics['relation_relations_scored']} relations (Kümmerle et al. 2009)"
        )
    s.text(txt + ".")
    if log.problems:
        s.table([[p] for p in log.problems], ["skipped log lines"])
    s.table(metrics)
    for name, png in figs.items():
        s.figure(png, name.removesuffix(".png").replace("_", " "))
    files["report"] = report.write(out / "report.html")
    return PipelineRun(out, metrics, files["report"], files, res, report, meta=meta, truth=truth)


def _map_figure(grid: GridMap, poses: np.ndarray, res: Any) -> bytes:
    fig, ax = new_figure(size=(7.0, 7.0))
    p = grid.probability()
    h, w = grid.shape
    o = grid.origin
    ext = (o.x, o.x + w * grid.resolution, o.y, o.y + h * grid.resolution)
    ax.imshow(1 - p, cmap="gray", origin="lower", extent=ext, vmin=0, vmax=1)
    ax.plot(poses[:, 0], poses[:, 1], lw=0.5, color="tab:blue", label="trajectory")
    if res is not None and len(res.graph.edges):
        e = res.graph.edges
        loop = e[:, 1] - e[:, 0] > 1
        g = res.graph.poses
        for a, b in e[loop][:400]:
            ax.plot(g[[a, b], 0], g[[a, b], 1], color="tab:red", lw=0.4, alpha=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("occupancy map, trajectory (blue), loop closures (red)")
    return save_figure(fig)


def _relation_figure(err: Any) -> bytes:
    fig, ax = new_figure(1, 2, size=(9.0, 3.5))
    ax[0].plot(err.trans, ".", ms=2)
    ax[0].set_xlabel("relation")
    ax[0].set_ylabel("translational error [m]")
    ax[1].plot(np.degrees(err.rot), ".", ms=2, color="tab:orange")
    ax[1].set_xlabel("relation")
    ax[1].set_ylabel("rotational error [deg]")
    return save_figure(fig)
