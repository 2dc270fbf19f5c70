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
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.viz.report import Report

__all__ = [
    "PipelineRun",
    "Progress",
    "check_outputs_not_inputs",
    "run_meta",
    "stage_progress",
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


def check_outputs_not_inputs(outputs: list[Path], inputs: list[Path]) -> None:
    """Refuse to run when an output file would replace one of the inputs."""
    ins = {os.path.realpath(p) for p in inputs}
    for o in outputs:
        if os.path.realpath(o) in ins:
            raise InvalidInputError(
                f"{o}: output would overwrite an input file; choose another --out directory"
            )
