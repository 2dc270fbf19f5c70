"""Shared plumbing of pipelines: run metadata and the metrics.json contract."""

from __future__ import annotations

import os
import platform
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

import numpy as np

from robopercept.core.atomic import atomic_write_json, json_safe
from robopercept.core.status import Status
from robopercept.viz.report import Report

__all__ = [
    "PipelineRun",
    "Progress",
    "input_paths",
    "run_meta",
    "stage_progress",
    "staged",
    "write_metrics",
]

R = TypeVar("R")

#: progress callback of every pipeline: ``progress(stage, done, total)``
Progress = Callable[[str, int, int], None]


@dataclass
class PipelineRun(Generic[R]):
    """What every ``run_<name>`` pipeline returns (DESIGN.md section 8).

    Attributes
    ----------
    out : Path
        The run directory.
    metrics : dict
        The flat ``{name: number}`` written to ``metrics.json``.
    report_path : Path
        ``out/report.html``.
    files : dict
        Name -> path of every data output the run wrote.
    result : R
        The typed result of the stages (e.g. ``CalibrationResult``, ``SlamResult``).
    report : Report
        The in-memory report (the demo combines them).
    status : Status
        ``ok`` unless the result failed or is questionable.
    truth : object or None
        The ground truth the metrics were computed against, when the source had any.
    """

    out: Path
    metrics: dict[str, float]
    report_path: Path
    files: dict[str, Path]
    result: R
    report: Report
    status: Status = Status.OK
    truth: Any = None
    meta: dict[str, Any] = field(default_factory=dict)

    def relocated(self, old: Path, new: Path) -> PipelineRun[R]:
        """Return this run with every path under ``old`` moved to ``new``.

        Used after the staging directory was swapped into place
        (:func:`robopercept.core.rundir.run_directory`).
        """

        def move(p: Path) -> Path:
            try:
                return Path(new) / Path(p).relative_to(old)
            except ValueError:
                return Path(p)

        self.out = move(self.out)
        self.report_path = move(self.report_path)
        self.files = {k: move(v) for k, v in self.files.items()}
        if isinstance(self.result, dict):  # the demo: its stages' runs
            for run in self.result.values():
                if isinstance(run, PipelineRun):
                    run.relocated(old, new)
        elif isinstance(getattr(self.result, "path", None), Path):  # e.g. a SimulatedRun
            self.result.path = move(self.result.path)  # type: ignore[union-attr]
        return self


def staged(
    *input_options: str,
) -> Callable[[Callable[..., PipelineRun]], Callable[..., PipelineRun]]:
    """Make a pipeline write into a staging directory swapped into ``out`` when it completes.

    ``input_options`` name the keyword options that hold input paths (besides ``source``): an
    ``out`` that contains any input is refused (see :func:`robopercept.core.rundir.run_directory`).
    """
    import functools

    from robopercept.core.rundir import run_directory

    def deco(fn: Callable[..., PipelineRun]) -> Callable[..., PipelineRun]:
        @functools.wraps(fn)
        def wrapper(source: Any = None, *, out: str | Path, **options: Any) -> PipelineRun:
            inputs = input_paths(source, *(options.get(k) for k in input_options))
            target = Path(os.path.abspath(out))
            with run_directory(target, inputs) as staging:
                run = fn(source, out=staging, **options)
            return run.relocated(staging, target)

        return wrapper

    return deco


def input_paths(*sources: object) -> list[Path]:
    """Return the existing files/folders among ``sources`` (paths or lists of them).

    An output directory must not contain any of them.
    """
    out: list[Path] = []
    for s in sources:
        items = s if isinstance(s, (list, tuple)) else [s]
        for it in items:
            if isinstance(it, (str, os.PathLike)) and os.path.exists(it):
                out.append(Path(it))
    return out


def stage_progress(progress: Progress | None, stage: str) -> Callable[[int, int], None] | None:
    """A stage's ``(done, total)`` callback reporting to a pipeline's ``progress`` as ``stage``."""
    if progress is None:
        return None
    return lambda done, total: progress(stage, done, total)


def run_meta(command: str, **extra: Any) -> dict[str, Any]:
    import cv2

    import robopercept

    return {
        "command": command,
        "robopercept_version": robopercept.__version__,
        "opencv_version": cv2.__version__,
        "numpy_version": np.__version__,
        "python": platform.python_version(),
        **extra,
    }


def write_metrics(path: Path, metrics: dict[str, float], meta: dict[str, Any]) -> Path:
    """``metrics.json``: flat ``{name: number}`` plus a ``"meta"`` object (DESIGN.md section 6)."""
    flat: dict[str, Any] = {}
    for k, v in metrics.items():
        fv = float(v)
        flat[k] = (
            int(v) if isinstance(v, (bool, int, np.integer)) else (fv if np.isfinite(fv) else None)
        )
    flat["meta"] = json_safe(meta)
    return atomic_write_json(path, flat)


def laser_input(
    source: str | os.PathLike[str] | None,
    out: str | os.PathLike[str],
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    what: str = "scans",
) -> Any:
    """The LaserLog of a laser pipeline's input (also read again for an export of its scans).

    ``source`` is a CARMEN log, a bag or a simulated run folder; None: the run's own ``out/sim``.
    ``what`` names the reader in errors.
    """
    from robopercept.io.datasets.simulated import laserlog_from_simulated
    from robopercept.io.rosbag import is_bag

    src = Path(out) / "sim" if source is None else Path(source)
    if src.is_dir() and not is_bag(src):
        return laserlog_from_simulated(src)
    return read_laser_log(src, what, scan_topic, odom_topic)


def read_laser_log(
    source: str | os.PathLike[str], what: str, scan_topic: str = "/scan", odom_topic: str = "/odom"
) -> Any:
    """A CARMEN log file, or a ROS bag's ``scan_topic`` + ``odom_topic``, as a LaserLog."""
    from robopercept.core.errors import InvalidInputError
    from robopercept.io.carmen import read_carmen
    from robopercept.io.rosbag import is_bag, laserlog_from_bag

    src = Path(source)
    if is_bag(src):
        return laserlog_from_bag(src, scan_topic, odom_topic)
    if not src.is_file():
        raise InvalidInputError(f"{what}: no such log file, bag or simulated run: {src}")
    return read_carmen(src)
