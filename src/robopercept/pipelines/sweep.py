"""``robopercept sweep``: one pipeline over seeds x datasets x option values.

Serially or on a Dask cluster, into one table (``sweep.csv``), one summary (``metrics.json``:
mean, median, std, min, max per metric) and one report with every metric's spread over the runs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.eval.sweep import SweepTable, sweep, sweep_tasks
from robopercept.pipelines._common import PipelineRun, Progress, run_meta, staged, write_metrics
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["PIPELINES", "pipeline_function", "run_sweep"]

#: pipeline name (as on the command line) -> (module, function)
PIPELINES: dict[str, tuple[str, str]] = {
    "calibrate": ("calibration", "run_calibration"),
    "sim": ("simulation", "run_simulation"),
    "drone": ("drone", "run_drone"),
    "track": ("tracking", "run_tracking"),
    "range": ("ranging", "run_ranging"),
    "slam": ("slam", "run_slam_pipeline"),
    "force": ("force", "run_force"),
    "map": ("mapping", "run_mapping"),
    "localize": ("localization", "run_localization"),
    "shop": ("shop", "run_shop"),
    "recognize": ("recognition", "run_recognition"),
}

#: metrics shown first in the report's plot (the headline of each pipeline)
_HEADLINE = (
    "balanced_accuracy",
    "rmse",
    "coverage95",
    "mota",
    "idf1",
    "hota",
    "nees",
    "ate",
    "position_rmse",
    "err_pct",
    "rms_px",
)


def pipeline_function(name: str) -> Callable[..., PipelineRun]:
    """The ``run_<name>`` function of a pipeline named as on the command line."""
    import importlib

    if name not in PIPELINES:
        raise InvalidInputError(f"pipeline: expected one of {', '.join(PIPELINES)}, got {name!r}")
    mod, fn = PIPELINES[name]
    return getattr(importlib.import_module(f"robopercept.pipelines.{mod}"), fn)


def _sources(source: Any) -> list[str | None]:
    if source is None:
        return [None]
    items = list(source) if isinstance(source, (list, tuple)) else [source]
    for s in items:
        if not os.path.exists(s):
            raise InvalidInputError(f"source: {s} does not exist")
    return [str(s) for s in items]


@staged("source")
def run_sweep(
    source: str | os.PathLike[str] | Sequence[str | os.PathLike[str]] | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    pipeline: str | Callable[..., Any] = "range",
    seeds: str | Sequence[int] | None = "0-9",
    vary: Mapping[str, Sequence[Any]] | None = None,
    scheduler: Any = "serial",
    n_workers: int = 2,
    keep_runs: bool = True,
    **options: Any,
) -> PipelineRun[SweepTable]:
    """Run a pipeline over seeds, datasets and option values and summarise every metric.

    Parameters
    ----------
    source : path or list of paths, optional
        The dataset(s) each seed runs on; None: the pipeline's embedded default.
    out : path
        Run directory: ``sweep.csv`` (one row per run), ``metrics.json`` (``<metric>_<stat>``
        for stat in mean, median, std, min, max), ``report.html`` and, with ``keep_runs``,
        ``runs/<label>/`` (each run's own outputs).
    seed : int
        The only seed when ``seeds`` is None.
    progress : callable, optional
        ``progress("runs", done, total)``.
    pipeline : str or callable
        ``calibrate``, ``sim``, ``drone``, ``track``, ``range``, ``slam``, or any module-level
        function with the pipeline signature.
    seeds : str or sequence of int
        ``"0-9"``, ``"0,3,7"`` or a list.
    vary : mapping, optional
        Option name -> values; every combination is run (e.g. ``{"robot": [1, 2, 3, 4, 5]}``).
    scheduler : str or distributed.Client
        ``serial``, ``local`` (a Dask ``LocalCluster`` of ``n_workers`` processes), a
        scheduler address, or a ``Client``.
    n_workers : int
        Workers of the local cluster.
    keep_runs : bool
        Keep each run's directory under ``out/runs``.
    **options
        Fixed options of every run.
    """
    out = Path(out)
    fn = pipeline_function(pipeline) if isinstance(pipeline, str) else pipeline
    name = pipeline if isinstance(pipeline, str) else getattr(fn, "__name__", "pipeline")
    tasks = sweep_tasks([seed] if seeds is None else seeds, _sources(source), vary)
    table = sweep(
        fn,
        tasks,
        out=out / "runs" if keep_runs else None,
        scheduler=scheduler,
        n_workers=n_workers,
        progress=progress,
        **options,
    )
    summary = table.summary()
    metrics: dict[str, float] = {"runs": len(table.rows), "runs_failed": len(table.failed())}
    for m, s in summary.items():
        for stat in ("mean", "median", "std", "min", "max"):
            metrics[f"{m}_{stat}"] = s[stat]
    csv = table.to_csv(out / "sweep.csv")
    meta = run_meta(
        "sweep",
        pipeline=name,
        seeds=sorted({t.seed for t in tasks}),
        sources=sorted({str(t.source) for t in tasks}),
        vary={k: list(v) for k, v in (vary or {}).items()},
        options={k: repr(v) for k, v in options.items()},
        scheduler=scheduler if isinstance(scheduler, str) else "client",
    )
    files = {"table": csv, "metrics": write_metrics(out / "metrics.json", metrics, meta)}
    report = _report(name, table, summary, tasks)
    path = report.write(out / "report.html")
    files["report"] = path
    if keep_runs:
        files["runs"] = out / "runs"
    return PipelineRun(out, metrics, path, files, table, report, meta=meta)


def _report(name: str, table: SweepTable, summary: dict, tasks: list) -> Report:
    seeds = sorted({t.seed for t in tasks})
    report = Report(
        f"robopercept sweep: {name}",
        meta={
            "runs": len(table.rows),
            "failed": len(table.failed()),
            "seeds": f"{seeds[0]}-{seeds[-1]}"
            if seeds == list(range(seeds[0], seeds[-1] + 1))
            else ",".join(map(str, seeds)),
        },
    )
    s = report.section(f"{name} over {len(table.rows)} runs")
    rows = [
        [m, int(v["n"]), v["mean"], v["median"], v["std"], v["min"], v["max"]]
        for m, v in summary.items()
    ]
    s.table(rows, ["metric", "runs", "mean", "median", "std", "min", "max"])
    # headline metrics first, otherwise in the runs' order (sorted() is stable)
    shown = sorted(summary, key=lambda m: not any(h in m for h in _HEADLINE))[:12]
    if shown and any(summary[m]["n"] > 0 for m in shown):
        cols = 3
        nrows = (len(shown) + cols - 1) // cols
        fig, axes = new_figure(nrows, cols, size=(10.0, 2.3 * nrows))
        axes = np.atleast_1d(axes).ravel()
        for ax, m in zip(axes, shown, strict=False):
            v = table.column(m)
            x = np.arange(len(v))
            ax.plot(x, v, "o", color="#4477aa", ms=4)
            if np.isfinite(v).any():
                ax.axhline(float(np.nanmedian(v)), color="#aa3377", lw=1, label="median")
            ax.set_title(m, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.set_xlabel("run", fontsize=7)
        for ax in axes[len(shown) :]:
            ax.axis("off")
        s.figure(save_figure(fig), "Each metric over the runs (line: median)")
    if table.failed():
        f = report.section("Failed runs")
        f.table([[r["label"], r["error"]] for r in table.failed()], ["run", "error"])
    per = report.section("Runs")
    keys = shown[:6]
    per.table(
        [
            [r["label"], r["status"], round(r["seconds"], 1), *[r.get(k) for k in keys]]
            for r in table.rows
        ],
        ["run", "status", "seconds", *keys],
    )
    return report
