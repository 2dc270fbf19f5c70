"""BLAS thread policy for loops of small matrix products.

A recursive filter multiplies matrices of tens to a few hundred rows thousands of times. Each
product is too small to split, and OpenBLAS's threads then spin-wait between calls: on this
2-core machine EKF-SLAM over Victoria Park took 61 s with the default two threads and 8.5 s
with one (the same numbers). :func:`serial_blas` pins the BLAS pool to one thread for such a
loop and restores it after. Large factorisations (the GP's) use more threads only when cores
are idle (:func:`blas_threads_for_idle`): beside other work, threads sharing a core slow a fit
down twofold.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator

from threadpoolctl import threadpool_limits

__all__ = ["blas_threads_for_idle", "idle_cores", "serial_blas", "usable_cores"]


@contextlib.contextmanager
def serial_blas() -> Iterator[None]:
    """Run the enclosed block with one BLAS thread (restored on exit, also on error)."""
    with threadpool_limits(1, "blas"):
        yield


def _cpu_times() -> tuple[float, float] | None:
    """(busy, total) jiffies over all CPUs from ``/proc/stat``; None where there is none."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            v = [float(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = v[3] + (v[4] if len(v) > 4 else 0.0)  # idle + iowait
    return sum(v) - idle, sum(v)


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def idle_cores(sample_s: float = 0.05) -> float:
    """Cores idle right now: usable cores minus what the machine is busy with.

    Measured from ``/proc/stat`` over ``sample_s`` s (this process sleeps meanwhile, so what
    is busy is other work); elsewhere from the 1-minute load average.
    """
    n = usable_cores()
    a = _cpu_times()
    if a is not None:
        time.sleep(sample_s)
        b = _cpu_times()
        if b is not None and b[1] > a[1]:
            busy = (b[0] - a[0]) / (b[1] - a[1]) * (os.cpu_count() or n)
            return max(0.0, n - busy)
    try:
        return max(0.0, n - os.getloadavg()[0])
    except (AttributeError, OSError):
        return float(n)


def blas_threads_for_idle() -> int:
    """BLAS threads worth using now: the idle cores, rounded (at least 1, at most the pool's).

    On the 2-core reference machine a GP fit at n = 2000 took 8.4 s on one thread and 7.9 s on
    two when the machine was idle, but 16.7 s on two (8.6 s on one) with another process
    busy on the second core: threads that share a core with other work wait for each other.
    """
    from threadpoolctl import threadpool_info

    # never above the pool's own size: a user's OPENBLAS_NUM_THREADS=1 stays 1
    pools = [p["num_threads"] for p in threadpool_info() if p.get("user_api") == "blas"]
    cap = max(pools) if pools else usable_cores()
    return max(1, min(cap, usable_cores(), int(idle_cores() + 0.5)))
