"""The switch that turns figure rendering off for runs whose files are thrown away.

Lives in ``core`` so that any layer (a sweep in ``eval``) can set it and ``viz`` can read it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar

__all__ = ["figures_enabled", "figures_off"]

_DRAW: ContextVar[bool] = ContextVar("robopercept_draw_figures", default=True)


@contextlib.contextmanager
def figures_off() -> Iterator[None]:
    """Within this block :func:`robopercept.viz.figures.save_figure` renders and writes nothing.

    For runs whose files are thrown away (a sweep that keeps only the metrics): rendering their
    PNGs was ~15 % of a ranging run.
    """
    token = _DRAW.set(False)
    try:
        yield
    finally:
        _DRAW.reset(token)


def figures_enabled() -> bool:
    """False inside :func:`figures_off`."""
    return _DRAW.get()
