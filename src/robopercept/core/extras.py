"""Lazy import of optional dependencies with an install hint when they are missing."""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

__all__ = ["EXTRAS", "available", "require"]

#: extra name -> import names it provides (the order of DESIGN.md section 5)
EXTRAS: dict[str, tuple[str, ...]] = {
    "dnn": ("onnxruntime",),
    "render": ("moderngl", "trimesh"),
    "eval": ("pycocotools",),
    "ros": ("rosbags", "mcap", "mcap_ros2"),
    "viz": ("rerun",),
    "ble": ("bleak", "serial", "bumble"),
    "h5": ("h5py",),
    "distributed": ("dask", "distributed"),
    "train": ("torch",),
    "fast": ("numba",),
}


def available(module: str) -> bool:
    """True when ``module`` can be imported (checked without importing it)."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def require(module: str, extra: str, feature: str = "") -> ModuleType:
    """Import and return ``module`` or raise :class:`MissingExtraError` naming ``extra``."""
    from robopercept.core.errors import MissingExtraError

    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(module, extra, feature) from None
