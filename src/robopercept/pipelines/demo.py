"""``robopercept demo``: every pipeline that exists, on embedded data, into one combined report."""

from __future__ import annotations

from pathlib import Path

from robopercept.core.errors import InvalidInputError
from robopercept.pipelines._common import PipelineRun, Progress, run_meta, staged, write_metrics
from robopercept.pipelines.calibration import run_calibration
from robopercept.pipelines.drone import run_drone
from robopercept.pipelines.force import run_force
from robopercept.pipelines.jenga import run_jenga
from robopercept.pipelines.localization import run_localization
from robopercept.pipelines.mapping import run_mapping
from robopercept.pipelines.ranging import run_ranging
from robopercept.pipelines.recognition import run_recognition
from robopercept.pipelines.shop import run_shop
from robopercept.pipelines.simulation import run_simulation
from robopercept.pipelines.slam import run_slam_pipeline
from robopercept.pipelines.tracking import run_tracking
from robopercept.pipelines.visual_localization import run_visual_localization
from robopercept.sim.run import SimConfig
from robopercept.viz import Report

__all__ = ["run_demo"]

#: the pipelines the demo runs, in order (their run directories are ``out/<name>``)
PIPELINES = (
    "calibration",
    "sim",
    "drone",
    "track",
    "range",
    "slam",
    "force",
    "map",
    "localize",
    "visual",
    "shop",
    "recognize",
    "jenga",
    "jenga-track",
)


@staged()
def run_demo(
    source: None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
) -> PipelineRun[dict[str, PipelineRun]]:
    """Run every pipeline on its embedded default into ``out/<pipeline>/`` and write one
    combined ``out/report.html`` and ``out/metrics.json`` (keys prefixed by pipeline).

    ``source`` must be None (the demo has no input of its own); ``run.result`` maps each
    pipeline's name to its :class:`PipelineRun`.
    """
    if source is not None:
        raise InvalidInputError(
            f"demo: takes no input (got {source!r}); run a pipeline on it instead"
        )
    out = Path(out)
    report = Report("robopercept demo", meta={"seed": seed})
    metrics: dict[str, float] = {}
    runs: dict[str, PipelineRun] = {}

    def keep(name: str, run: PipelineRun, pick=lambda k: True) -> None:
        runs[name] = run
        report.extend(run.report)
        metrics.update({f"{name}_{k}": v for k, v in run.metrics.items() if pick(k)})

    keep("calibration", run_calibration(out=out / "calibration", seed=seed, progress=progress))
    keep(
        "sim",
        run_simulation(
            "office",
            out=out / "sim",
            steps=150,
            seed=seed,
            config=SimConfig(image_every=50),
            progress=progress,
        ),
    )
    keep(
        "drone",
        run_drone(out=out / "drone", n_frames=30, seed=seed, progress=progress),
        lambda k: k.startswith(("window_", "area_err")),
    )
    keep(
        "range",
        run_ranging(
            out=out / "range",
            features=("pca",),
            gbp=False,
            n_train=16,
            n_test=6,
            seed=seed,
            progress=progress,
        ),
        lambda k: k.startswith(("pca_gp", "map_")),
    )
    keep(
        "slam",
        run_slam_pipeline(
            out=out / "slam",
            method="fastslam2",
            particles=100,
            steps=1000,
            seed=seed,
            progress=progress,
        ),
        lambda k: k in ("ate_rmse_m", "landmark_rmse_m"),
    )
    keep(
        "track",
        run_tracking(out=out / "track", seed=seed, progress=progress),
        lambda k: k in ("mota", "idf1", "hota", "id_switches", "motp"),
    )
    keep(
        "force",
        run_force(out=out / "force", seed=seed, progress=progress, n_stream=6),
        lambda k: k.startswith(("balanced_accuracy", "threshold", "stream_", "free_", "stuck_")),
    )
    keep(
        "map",
        run_mapping(out=out / "map", seed=seed, progress=progress, steps=600),
        lambda k: k in ("ate_rmse_m", "map_occupied_f1", "loop_closures", "realtime_factor"),
    )
    keep(  # the map stage's simulated run, localized on the map of its true poses
        "localize",
        run_localization(
            runs["map"].out / "sim", out=out / "localize", seed=seed, progress=progress
        ),
        lambda k: k in ("position_rmse_m", "heading_rmse_deg", "nees_median", "particles_mean"),
    )
    keep(  # the visual fly-through at half resolution (320x240) to keep the demo short
        "visual",
        run_visual_localization(out=out / "visual", seed=seed, progress=progress, image_scale=0.5),
        lambda k: (
            k
            in (
                "ate_m",
                "ate_dead_reckoning_m",
                "nees_mean",
                "landmark_rmse_m",
                "association_purity",
            )
        ),
    )
    keep(
        "shop",
        run_shop(out=out / "shop", seed=seed, progress=progress),
        lambda k: (
            k in ("items_collected", "base_collisions", "arm_collisions", "localization_ate_m")
        ),
    )
    keep(  # the shopper's vision tier compared: HSV thresholds vs the scikit-learn classifiers
        "recognize",
        run_recognition(out=out / "recognize", seed=seed, progress=progress, train=12, test=10),
        lambda k: k.endswith("light20_f1_mean") or k.startswith("located_depth"),
    )
    from robopercept.core.extras import available

    if available("onnxruntime"):  # the bundled segmenter needs the [dnn] extra
        keep(  # the Jenga arm's tower analysis on a rendered tower with truth
            "jenga",
            run_jenga(out=out / "jenga", seed=seed, progress=progress, n_frames=1),
            lambda k: k.startswith("truth_") or k in ("levels_found_first", "slots_present"),
        )
    from robopercept.pipelines.jenga_track import run_jenga_track

    keep(  # the eye-in-hand approach: the target block tracked to the pre-push pose
        "jenga-track",
        run_jenga_track(out=out / "jenga-track", seed=seed, progress=progress, n_frames=24),
        lambda k: k.startswith("truth_") or k in ("lost_frames", "track_ms_median"),
    )
    meta = run_meta("demo", seed=seed, pipelines=[p for p in PIPELINES if p in runs])
    files = {"metrics": write_metrics(out / "metrics.json", metrics, meta)}
    path = report.write(out / "report.html", plots=False)  # each stage wrote its own plots/
    files["report"] = path
    return PipelineRun(out, metrics, path, files, runs, report, meta=meta)
