"""Shared fixtures: the real-data root from $ROBOPERCEPT_DATA (default ../shared/data)."""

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
