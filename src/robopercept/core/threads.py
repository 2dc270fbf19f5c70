"""BLAS thread policy for loops of small matrix products.

A recursive filter multiplies matrices of tens to a few hundred rows thousands of times. Each
product is too small to split, and OpenBLAS's threads then spin-wait between calls: on this
2-core machine EKF-SLAM over Victoria Park took 61 s with the default two threads and 8.5 s
with one (the same numbers). :func:`serial_blas` pins the BLAS pool to one thread for such a
loop and restores it after; large one-off factorisations (the GP's Cholesky) keep their own
policy in :mod:`robopercept.learn.gp`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from threadpoolctl import threadpool_limits

__all__ = ["serial_blas"]


@contextlib.contextmanager
def serial_blas() -> Iterator[None]:
    """Run the enclosed block with one BLAS thread (restored on exit, also on error)."""
    with threadpool_limits(1, "blas"):
        yield
