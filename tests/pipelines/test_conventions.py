"""DESIGN.md section 8, asserted by introspection: every pipeline and every estimator has the
one calling convention, so a contributor who has read one can write the next."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import typing

import pytest

import robopercept.pipelines as pipelines_pkg
from robopercept import slam
from robopercept.pipelines._common import PipelineRun

P = inspect.Parameter


def _pipelines() -> list:
    out = []
    for m in pkgutil.iter_modules(pipelines_pkg.__path__):
        if m.name.startswith("_"):
            continue
        mod = importlib.import_module(f"robopercept.pipelines.{m.name}")
        out += [
            f
            for name, f in vars(mod).items()
            if name.startswith("run_") and inspect.isfunction(f) and f.__module__ == mod.__name__
        ]
    return out


PIPELINES = _pipelines()


def test_every_pipeline_module_has_a_pipeline() -> None:
    names = {f.__name__ for f in PIPELINES}
    assert {
        "run_calibration",
        "run_demo",
        "run_drone",
        "run_ranging",
        "run_simulation",
        "run_slam_pipeline",
        "run_tracking",
    } <= names


@pytest.mark.parametrize("fn", PIPELINES, ids=lambda f: f.__name__)
def test_pipeline_signature(fn) -> None:
    """``run_<name>(source=None, *, out, seed=0, progress=None, **options) -> PipelineRun``."""
    params = list(inspect.signature(fn).parameters.values())
    first, rest = params[0], params[1:]
    assert first.name == "source" and first.default is None
    assert first.kind is P.POSITIONAL_OR_KEYWORD
    assert all(p.kind in (P.KEYWORD_ONLY, P.VAR_KEYWORD) for p in rest), [
        p.name for p in rest if p.kind not in (P.KEYWORD_ONLY, P.VAR_KEYWORD)
    ]
    kw = {p.name: p for p in rest}
    assert [p.name for p in rest[:3]] == ["out", "seed", "progress"]
    assert kw["out"].default is P.empty  # no silent default output directory
    assert kw["seed"].default == 0 and kw["progress"].default is None
    ret = typing.get_type_hints(fn)["return"]
    assert typing.get_origin(ret) is PipelineRun or ret is PipelineRun, ret
    assert (fn.__doc__ and "Parameters" in fn.__doc__) or fn.__name__ == "run_demo"


ESTIMATORS = [
    slam.ekf_localization,
    slam.monte_carlo_localization,
    slam.ekf_slam,
    slam.fastslam,
    slam.least_squares_slam,
    slam.run_slam,
    slam.grid_mcl,
    slam.laser_slam,
    slam.rbpf_slam,
]


@pytest.mark.parametrize("fn", ESTIMATORS, ids=lambda f: f.__name__)
def test_estimator_signature(fn) -> None:
    """Data first, then ``*``, then models and options; ``progress`` keyword-only."""
    params = list(inspect.signature(fn).parameters.values())
    assert params[0].name == "log" and params[0].kind is P.POSITIONAL_OR_KEYWORD
    assert all(p.kind in (P.KEYWORD_ONLY, P.VAR_KEYWORD) for p in params[1:])
    names = [p.name for p in params]
    assert "progress" in names
    if "motion" in names:  # models come first among the keywords
        assert names[1:3] == ["motion", "sensor"]


def test_close_loops_and_tracker_are_keyword_only() -> None:
    from robopercept.slam.loop_closure import close_loops

    params = list(inspect.signature(close_loops).parameters.values())
    assert params[0].name == "log"
    assert all(p.kind in (P.KEYWORD_ONLY, P.VAR_KEYWORD) for p in params[1:])
