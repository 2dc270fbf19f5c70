"""numba for inner loops (planners, FastSLAM) when ``robopercept[fast]`` is installed.

Set ``ROBOPERCEPT_NO_NUMBA=1`` to force the plain-Python/numpy path; the same source runs
either way.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from functools import cache
from typing import Any

from robopercept.core.extras import available

__all__ = ["compiled", "optional_kernel", "use_numba"]


def use_numba() -> bool:
    """True when numba is installed and not disabled by ``ROBOPERCEPT_NO_NUMBA``."""
    return os.environ.get("ROBOPERCEPT_NO_NUMBA", "") in ("", "0") and available("numba")


@cache
def compiled(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` compiled with ``numba.njit(cache=True, nogil=True)`` (built on first use)."""
    import numba

    return numba.njit(cache=True, nogil=True)(fn)


def optional_kernel(module: str, name: str) -> Callable[..., Any] | None:
    """``module.name`` compiled by :func:`compiled`, or None when numba is off or missing.

    The caller then takes its numpy path, which gives the same results.
    """
    if not use_numba():
        return None
    return compiled(getattr(importlib.import_module(module), name))
