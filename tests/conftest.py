"""Shared fixtures: the real-data root from $ROBOPERCEPT_DATA (default ../shared/data), and one
demo run shared by the demo's test and the docs-site build (both in xdist group "demo")."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def data_root() -> Path:
    return Path(os.environ.get("ROBOPERCEPT_DATA", ROOT.parent / "shared" / "data")).resolve()


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return data_root()


def need_dataset(name: str) -> Path:
    """Path of a dataset under $ROBOPERCEPT_DATA; skip with the reason when it is absent."""
    p = data_root() / name
    if not p.is_dir():
        pytest.skip(f"dataset {name!r} not found under {data_root()} (set ROBOPERCEPT_DATA)")
    return p


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory):
    """``robopercept demo`` at seed 0, run once per test worker that needs it (~150 s)."""
    from robopercept.pipelines.demo import run_demo

    return run_demo(out=tmp_path_factory.mktemp("demo") / "demo", seed=0)


@pytest.fixture(scope="session")
def rrd_columns():
    """A reader of Rerun recordings: ``read(path)`` -> per entity path, every column's values
    over all chunks in row order (needs the ``[viz]`` extra)."""
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    def read(rrd: Path) -> dict[str, dict[str, list]]:
        out: dict[str, dict[str, list]] = {}
        for chunk in RrdReader(rrd).stream().to_chunks():
            batch = chunk.to_record_batch()
            cols = out.setdefault(str(chunk.entity_path), {})
            for name in batch.schema.names:
                cols.setdefault(name, []).extend(batch.column(name).to_pylist())
        return out

    return read
