"""``robopercept demo``: every pipeline that exists, on embedded data, into one combined report."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from robopercept.pipelines._common import run_meta, write_metrics
from robopercept.pipelines.calibration import run_calibration
from robopercept.pipelines.drone import run_drone
from robopercept.pipelines.ranging import run_ranging
from robopercept.pipelines.simulation import run_simulation
from robopercept.pipelines.slam import run_slam_pipeline
from robopercept.pipelines.tracking import run_tracking
from robopercept.sim.run import SimConfig
from robopercept.viz import Report

__all__ = ["DemoRun", "run_demo"]


@dataclass
class DemoRun:
    out: Path
    report_path: Path
    metrics: dict[str, float]


def run_demo(
    out: str | Path, seed: int = 0, progress: Callable[[str, int, int], None] | None = None
) -> DemoRun:
    """Run each pipeline into ``out/<pipeline>/`` and write ``out/report.html`` and ``out/metrics.json``."""
    out = Path(out)
    report = Report("robopercept demo", meta={"seed": seed})
    metrics: dict[str, float] = {}

    def stage(name: str) -> Callable[[int, int], None] | None:
        return None if progress is None else (lambda i, n: progress(name, i, n))

    cal = run_calibration(None, out / "calibration", seed=seed, progress=stage("calibration"))
    report.extend(cal.report)
    metrics.update({f"calibration_{k}": v for k, v in cal.metrics.items()})

    sim = run_simulation(
        "office",
        out / "sim",
        steps=150,
        seed=seed,
        config=SimConfig(image_every=50),
        progress=stage("simulation"),
    )
    report.extend(sim.report)
    metrics.update({f"sim_{k}": v for k, v in sim.metrics.items()})

    dr = run_drone(out / "drone", n_frames=30, seed=seed, progress=stage("drone"))
    report.extend(dr.report)
    metrics.update(
        {f"drone_{k}": v for k, v in dr.metrics.items() if k.startswith(("window_", "area_err"))}
    )

    rg = run_ranging(
        out / "range",
        features=("pca",),
        gbp=False,
        n_train=16,
        n_test=6,
        seed=seed,
        progress=stage("range"),
    )
    report.extend(rg.report)
    metrics.update(
        {f"range_{k}": v for k, v in rg.metrics.items() if k.startswith(("pca_gp", "map_"))}
    )

    sl = run_slam_pipeline(
        None, out / "slam", "fastslam2", 100, steps=1000, seed=seed, progress=stage("slam")
    )
    report.extend(sl.report)
    metrics.update(
        {f"slam_{k}": v for k, v in sl.metrics.items() if k in ("ate_rmse_m", "landmark_rmse_m")}
    )

    trk = run_tracking(None, out / "track", seed=seed, progress=stage("tracking"))
    report.extend(trk.report)
    metrics.update(
        {
            f"track_{k}": v
            for k, v in trk.metrics.items()
            if k in ("mota", "idf1", "hota", "id_switches", "motp")
        }
    )

    write_metrics(
        out / "metrics.json",
        metrics,
        run_meta(
            "demo", seed=seed, pipelines=["calibration", "sim", "drone", "track", "range", "slam"]
        ),
    )
    path = report.write(out / "report.html", plots=False)  # each stage wrote its own plots/
    return DemoRun(out, path, metrics)
