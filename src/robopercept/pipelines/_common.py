"""Shared plumbing of pipelines: run metadata and the metrics.json contract."""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.atomic import atomic_write_json
from robopercept.core.errors import InvalidInputError

__all__ = ["check_outputs_not_inputs", "run_meta", "write_metrics"]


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
    flat["meta"] = meta
    return atomic_write_json(path, flat)


def check_outputs_not_inputs(outputs: list[Path], inputs: list[Path]) -> None:
    """Refuse to run when an output file would replace one of the inputs."""
    ins = {os.path.realpath(p) for p in inputs}
    for o in outputs:
        if os.path.realpath(o) in ins:
            raise InvalidInputError(
                f"{o}: output would overwrite an input file; choose another --out directory"
            )
