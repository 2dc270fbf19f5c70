"""Figure helpers on matplotlib's Agg backend (imported lazily, no display needed)."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

from robopercept.core.atomic import atomic_write_bytes
from robopercept.core.figures import figures_enabled

__all__ = ["new_figure", "printable", "save_figure"]


def printable(text: str) -> str:
    """``text`` with undecodable bytes of file names (surrogate escapes) shown as ``\\xff``.

    ``os.listdir`` keeps a non-UTF-8 name's bytes as lone surrogates; matplotlib and UTF-8
    output refuse those (reliability D1, the calibration plots).
    """
    return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")


def new_figure(
    nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (6.4, 4.0)
) -> tuple[Any, Any]:
    """``(fig, axes)`` on a non-interactive Agg canvas (independent of pyplot's global state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols)
    return fig, axes


def save_figure(fig: Any, path: str | os.PathLike[str] | None = None) -> bytes:
    """Render ``fig`` to PNG bytes and, if ``path`` is given, write them atomically.

    Inside :func:`robopercept.core.figures.figures_off` nothing is rendered or written and ``b""`` is returned.
    """
    import warnings

    if not figures_enabled():
        return b""

    buf = io.BytesIO()
    with warnings.catch_warnings():
        # matplotlib warns when placing a legend at loc="best" took over a second: a timing
        # remark (it fires on a loaded machine), not a problem with the figure
        warnings.filterwarnings("ignore", message='Creating legend with loc="best"')
        fig.savefig(buf, format="png")
    data = buf.getvalue()
    if path is not None:
        atomic_write_bytes(Path(path), data)
    return data
