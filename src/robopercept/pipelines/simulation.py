"""Simulation pipeline: write a dataset with :func:`robopercept.sim.run.simulate`, then a map
figure, sample images, metrics.json and report.html describing it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopercept.io.datasets.simulated import SimulatedRun, load_simulated
from robopercept.pipelines._common import run_meta, write_metrics
from robopercept.sim.run import SimConfig, simulate
from robopercept.sim.world import World
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["SimulationRun", "dead_reckoning", "run_simulation"]


@dataclass
class SimulationRun:
    data: SimulatedRun
    metrics: dict[str, float]
    report: Report
    report_path: Path


def dead_reckoning(start: np.ndarray, odometry: np.ndarray) -> np.ndarray:
    """Integrate ``rot1 trans rot2`` increments (``odometry.csv`` columns 3..5) from ``start``."""
    poses = [np.asarray(start, dtype=np.float64)]
    for r1, tr, r2 in odometry[:, 3:6]:
        x, y, th = poses[-1]
        th1 = th + r1
        poses.append(np.array([x + tr * np.cos(th1), y + tr * np.sin(th1), th1 + r2]))
    return np.array(poses)


def _map_figure(world: World, run: SimulatedRun) -> bytes:
    fig, ax = new_figure(size=(7.5, 6.0))
    for w in world.walls:
        ax.plot(w.points[:, 0], w.points[:, 1], "k-", lw=2)
    for b in world.boxes:
        f = np.vstack([b.footprint(), b.footprint()[:1]])
        ax.fill(f[:, 0], f[:, 1], color=np.asarray(b.surface.color) / 255, alpha=0.6)
    lm = run.landmarks
    ax.scatter(lm.xy[:, 0], lm.xy[:, 1], c="tab:red", marker="^", s=30, label="landmarks")
    gt = run.truth.poses
    dr = dead_reckoning(gt[0], run.odometry)
    ax.plot(gt[:, 0], gt[:, 1], "g-", lw=1.5, label="ground truth")
    ax.plot(dr[:, 0], dr[:, 1], "r--", lw=1, label="odometry (dead reckoning)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{world.name}: {len(gt)} steps")
    return save_figure(fig)


def run_simulation(
    scenario: str = "office",
    out: str | Path = "out/sim",
    steps: int = 300,
    seed: int = 0,
    config: SimConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationRun:
    out = Path(out)
    sim = simulate(scenario, out, steps, seed, config, progress=progress)
    data = load_simulated(out)
    report = Report(
        "robopercept sim", meta={"scenario": sim.world.name, "seed": seed, "steps": steps}
    )
    s = report.section(f"Simulated dataset: {sim.world.name}")
    metrics: dict[str, float] = {"steps": steps}
    if data.meta["kind"] == "robot":
        gt = data.truth.poses
        path = float(np.sum(np.linalg.norm(np.diff(gt[:, :2], axis=0), axis=1)))
        dr = dead_reckoning(gt[0], data.odometry)
        per_step = np.bincount(
            np.searchsorted(data.truth.stamp, data.measurements["t"]), minlength=len(gt)
        )
        valid = np.mean([np.mean(sc.valid) for sc in data.scans]) if data.scans else 0.0
        metrics.update(
            path_length_m=path,
            duration_s=float(data.truth.stamp[-1]),
            landmarks=len(data.landmarks),
            landmark_measurements_per_step=float(per_step.mean()),
            laser_valid_fraction=float(valid),
            dead_reckoning_final_error_m=float(np.linalg.norm(dr[-1, :2] - gt[-1, :2])),
            panoramas=len(data.images("panorama")),
        )
        s.figure(_map_figure(sim.world, data), "Map, ground truth and dead-reckoned odometry")
    else:
        metrics.update(
            frames=len(data.images("pinhole")), mean_range_m=float(np.nanmean(data.ranges[:, 1]))
        )
    s.table(metrics)
    for kind in ("panorama", "donut", "pinhole"):
        imgs = data.images(kind)
        if imgs:
            mid = imgs[len(imgs) // 2]
            s.figure(mid, f"{kind} image {mid.name}")
    write_metrics(
        out / "metrics.json",
        metrics,
        run_meta("sim", scenario=sim.world.name, seed=seed, steps=steps),
    )
    path = report.write(out / "report.html")
    return SimulationRun(data, metrics, report, path)
