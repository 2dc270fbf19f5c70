"""save_figure: matplotlib's timing remark about loc="best" legends is not a user warning."""

from __future__ import annotations

import itertools
import warnings

import matplotlib.legend

from robopercept.viz import new_figure, save_figure


def test_slow_best_legend_placement_does_not_warn(monkeypatch) -> None:
    clock = itertools.count(0.0, 2.0)  # every call 2 s later: placement "took" over a second
    monkeypatch.setattr(matplotlib.legend.time, "perf_counter", lambda: next(clock))
    fig, ax = new_figure()
    ax.plot([0, 1, 2], [0, 1, 0], label="a")
    ax.legend()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        png = save_figure(fig)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
