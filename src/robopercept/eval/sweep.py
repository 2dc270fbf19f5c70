"""Seed and dataset sweeps.

Run one pipeline over seeds x sources x option values, serially or on Dask, and summarise every
metric (mean, median, spread, best and worst run).

A sweep is how an accuracy claim is checked beyond the one seed a test happens to use. The runner
is any picklable callable with the pipeline signature ``fn(source, *, out, seed, **options)``
returning an object with ``metrics`` (a :class:`~robopercept.pipelines._common.PipelineRun`);
:func:`robopercept.pipelines.sweep.run_sweep` resolves pipeline names and writes the report.
A Dask run gives the same numbers as a serial one: each task is the same deterministic call,
its randomness seeded by the task's seed only.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.figures import figures_off

__all__ = ["SweepTable", "SweepTask", "parse_seeds", "sweep", "sweep_tasks"]

#: a sweep's progress callback: ``progress(stage, done, total)``
Progress = Callable[[str, int, int], None]

_MAX_TASKS = 100_000


@dataclass(frozen=True)
class SweepTask:
    """One run of a sweep.

    Attributes
    ----------
    label : str
        Unique, file-name-safe name of the run (its sub-directory).
    seed : int
        The run's seed.
    source : str or None
        The run's input (None: the pipeline's embedded default).
    options : dict
        The swept option values of this run (besides the sweep's fixed options).
    """

    label: str
    seed: int
    source: str | None = None
    options: dict[str, Any] = field(default_factory=dict)


@dataclass
class SweepTable:
    """One row per run: its task, status, error (failed runs) and metrics.

    Attributes
    ----------
    rows : list of dict
        ``label``, ``seed``, ``source``, each swept option, ``status``, ``error``, ``seconds``
        and every metric the run reported.
    metrics : list of str
        Metric names, in the order the first run reported them.
    """

    rows: list[dict[str, Any]]
    metrics: list[str]

    def column(self, name: str) -> np.ndarray:
        """Values of one metric over the runs that completed (NaN where a run lacks it)."""
        return np.array(
            [float(r.get(name, math.nan)) for r in self.rows if r["status"] != "failed"],
            dtype=np.float64,
        )

    def failed(self) -> list[dict[str, Any]]:
        """The rows of runs that raised."""
        return [r for r in self.rows if r["status"] == "failed"]

    def summary(self) -> dict[str, dict[str, float]]:
        """Per metric: ``n`` finite values, ``mean``, ``median``, ``std``, ``min``, ``max``.

        Also the ``spread`` (max - min). Non-finite values are left out of the statistics and
        counted in ``n_nonfinite``.
        """
        out: dict[str, dict[str, float]] = {}
        for m in self.metrics:
            v = self.column(m)
            ok = v[np.isfinite(v)]
            if len(ok) == 0:
                s = dict.fromkeys(("mean", "median", "std", "min", "max", "spread"), math.nan)
            else:
                s = {
                    "mean": float(ok.mean()),
                    "median": float(np.median(ok)),
                    "std": float(ok.std(ddof=1)) if len(ok) > 1 else 0.0,
                    "min": float(ok.min()),
                    "max": float(ok.max()),
                    "spread": float(ok.max() - ok.min()),
                }
            out[m] = {"n": float(len(ok)), "n_nonfinite": float(len(v) - len(ok)), **s}
        return out

    def to_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write the rows as CSV (atomically); returns the path."""
        import csv
        import io

        from robopercept.core.atomic import atomic_write_text

        keys: list[str] = []
        for r in self.rows:
            keys += [k for k in r if k not in keys and k not in self.metrics]
        keys += self.metrics
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=keys, restval="", lineterminator="\n")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k, "")) for k in keys})
        return atomic_write_text(path, buf.getvalue())


def parse_seeds(spec: str | int | Iterable[int]) -> list[int]:
    """Seeds from ``"0-9"``, ``"0,3,7"``, ``"0-4,10"``, an int or an iterable of ints.

    Raises
    ------
    InvalidInputError
        For an empty, negative, malformed or duplicated seed list.
    """
    if isinstance(spec, (int, np.integer)):
        seeds = [int(spec)]
    elif isinstance(spec, str):
        seeds = []
        for part in spec.replace(" ", "").split(","):
            m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
            if not m:
                raise InvalidInputError(
                    f"seeds: expected e.g. 0-9 or 0,3,7, got {spec!r} (bad part {part!r})"
                )
            lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
            if hi < lo:
                raise InvalidInputError(f"seeds: range {part!r} runs backwards")
            if hi - lo >= _MAX_TASKS:
                raise InvalidInputError(f"seeds: range {part!r} has more than {_MAX_TASKS} seeds")
            seeds += range(lo, hi + 1)
    else:
        seeds = [int(s) for s in spec]
    if not seeds:
        raise InvalidInputError("seeds: expected at least one seed")
    if any(s < 0 for s in seeds):
        raise InvalidInputError(f"seeds: expected non-negative seeds, got {min(seeds)}")
    if len(set(seeds)) != len(seeds):
        raise InvalidInputError(f"seeds: {spec!r} lists a seed twice")
    return seeds


def _slug(v: object) -> str:
    s = os.path.basename(str(v).rstrip("/")) if isinstance(v, (str, os.PathLike)) else str(v)
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", s)[:60] or "_"


def sweep_tasks(
    seeds: str | int | Iterable[int],
    sources: Sequence[str | os.PathLike[str] | None] = (None,),
    vary: Mapping[str, Sequence[Any]] | None = None,
) -> list[SweepTask]:
    """The full grid of runs: every source x every combination of ``vary`` values x every seed."""
    seed_list = parse_seeds(seeds)
    srcs = [None if s is None else str(s) for s in (sources or (None,))]
    vary = dict(vary or {})
    for k, vals in vary.items():
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]*", k):
            raise InvalidInputError(f"vary: option name {k!r} is not a valid name")
        if len(vals) == 0:
            raise InvalidInputError(f"vary: option {k!r} has no values")
    combos = [dict(zip(vary, c, strict=True)) for c in itertools.product(*vary.values())]
    n = len(srcs) * len(combos) * len(seed_list)
    if n > _MAX_TASKS:
        raise InvalidInputError(f"sweep: {n} runs requested, at most {_MAX_TASKS}")
    tasks, seen = [], set()
    for src, combo, seed in itertools.product(srcs, combos, seed_list):
        parts = ([] if src is None or len(srcs) == 1 else [_slug(src)]) + [
            f"{k}={_slug(v)}" for k, v in combo.items()
        ]
        label = "_".join([*parts, f"seed{seed}"])
        while label in seen:  # two sources with the same base name
            label += "_"
        seen.add(label)
        tasks.append(SweepTask(label, seed, src, combo))
    return tasks


def _run_task(
    fn: Callable[..., Any], task: SweepTask, out: str | None, options: dict[str, Any]
) -> dict[str, Any]:
    """Run one task; never raises (a failed run is a row with its error)."""
    row: dict[str, Any] = {
        "label": task.label,
        "seed": task.seed,
        "source": task.source,
        **task.options,
    }
    t0 = time.perf_counter()
    tmp = None
    if out is None:
        tmp = tempfile.mkdtemp(prefix="robopercept-sweep-")
        run_out = os.path.join(tmp, task.label)
    else:
        run_out = os.path.join(out, task.label)
    try:
        # a run that is thrown away needs no figures (its metrics are what is kept)
        with figures_off() if tmp is not None else contextlib.nullcontext():
            run = fn(task.source, out=run_out, seed=task.seed, **{**options, **task.options})
        metrics = dict(getattr(run, "metrics", run))
        row["status"] = str(getattr(run, "status", "ok"))
        row["error"] = None
        row["metrics"] = {k: float(v) for k, v in metrics.items()}
    except Exception as exc:  # one failed run is a row, not the end of a sweep
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}", metrics={})
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    row["seconds"] = time.perf_counter() - t0
    return row


def _client(scheduler: Any, n_workers: int) -> tuple[Any, Any]:
    """(client, cluster-to-close) for ``"local"``, an address or an existing Client."""
    from robopercept.core.extras import require

    require("distributed", "distributed", "sweeps on Dask")
    from distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        return scheduler, None
    if scheduler == "local":
        try:
            cluster = LocalCluster(
                n_workers=n_workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=40,
            )
        except RuntimeError as exc:
            raise InvalidInputError(
                f"scheduler local: the Dask workers did not start ({exc}); a script that runs "
                "a sweep on a local cluster must do so under `if __name__ == '__main__':` "
                "(workers are new processes that import the script)"
            ) from None
        return Client(cluster), cluster
    try:
        return Client(str(scheduler), timeout=10), None
    except (OSError, TimeoutError) as exc:
        raise InvalidInputError(
            f"scheduler: cannot connect to the Dask scheduler at {scheduler!r} ({exc})"
        ) from None


def sweep(
    fn: Callable[..., Any],
    tasks: Sequence[SweepTask],
    *,
    out: str | os.PathLike[str] | None = None,
    scheduler: Any = "serial",
    n_workers: int = 2,
    progress: Progress | None = None,
    **options: Any,
) -> SweepTable:
    """Run ``fn`` once per task and collect the metrics table.

    Parameters
    ----------
    fn : callable
        ``fn(source, *, out, seed, **options)`` returning an object with ``metrics`` (a pipeline's
        ``run_<name>``). Must be importable by name on Dask workers (a module-level function).
    tasks : sequence of SweepTask
        From :func:`sweep_tasks`.
    out : path, optional
        Directory for the runs (``out/<label>/``); None keeps only the metrics.
    scheduler : str or distributed.Client
        ``"serial"`` (this process), ``"local"`` (a Dask ``LocalCluster`` of ``n_workers``
        single-threaded processes), a scheduler address such as ``"tcp://host:8786"``, or a
        connected ``Client``.
    n_workers : int
        Workers of the local cluster.
    progress : callable, optional
        ``progress("runs", done, total)`` as runs complete.
    **options
        Passed to every run.

    Returns
    -------
    SweepTable
        Rows in task order whatever the completion order.

    Raises
    ------
    RoboperceptError
        When every run failed (the first run's error); a sweep with some failed runs returns
        them as rows with ``status = "failed"``.
    """
    tasks = list(tasks)
    if not tasks:
        raise InvalidInputError("sweep: no runs to do")
    if n_workers < 1:
        raise InvalidInputError(f"n_workers: expected >= 1, got {n_workers}")
    out_s = None if out is None else os.fspath(out)
    done: dict[str, dict[str, Any]] = {}
    if scheduler == "serial":
        for i, t in enumerate(tasks):
            done[t.label] = _run_task(fn, t, out_s, options)
            if progress:
                progress("runs", i + 1, len(tasks))
    else:
        client, cluster = _client(scheduler, n_workers)
        try:
            from distributed import as_completed

            futures = [client.submit(_run_task, fn, t, out_s, options, pure=False) for t in tasks]
            for i, fut in enumerate(as_completed(futures)):
                row = fut.result()
                done[row["label"]] = row
                if progress:
                    progress("runs", i + 1, len(tasks))
        finally:
            if cluster is not None:
                client.close()
                cluster.close()
    rows = [done[t.label] for t in tasks]
    if all(r["status"] == "failed" for r in rows):
        raise InvalidInputError(f"sweep: every run failed; the first: {rows[0]['error']}")
    metrics: list[str] = []
    for r in rows:
        metrics += [k for k in r["metrics"] if k not in metrics]
    flat = []
    for r in rows:
        m = r.pop("metrics")
        flat.append({**r, **m})
    return SweepTable(flat, metrics)
