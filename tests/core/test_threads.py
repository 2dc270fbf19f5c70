"""BLAS thread policy: one thread in filter loops, idle cores for large fits, the user's cap kept."""

from __future__ import annotations

import subprocess
import sys
import time

from threadpoolctl import threadpool_info, threadpool_limits

from robopercept.core.threads import blas_threads_for_idle, idle_cores, serial_blas, usable_cores


def _blas_threads() -> int:
    return max(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")


def test_serial_blas_pins_and_restores() -> None:
    before = _blas_threads()
    with serial_blas():
        assert _blas_threads() == 1
    assert _blas_threads() == before


def test_idle_cores_see_other_work_and_the_cap_is_kept() -> None:
    n = usable_cores()
    assert 0.0 <= idle_cores() <= n
    with threadpool_limits(1, "blas"):  # a user's OPENBLAS_NUM_THREADS=1 is never raised
        assert blas_threads_for_idle() == 1
    quiet = idle_cores(0.2)
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)
        busy = idle_cores(0.2)
    finally:
        burner.kill()
        burner.wait()
    # one spinning process takes about one core (unless the machine was already full)
    assert busy <= quiet - 0.5 or quiet < 0.8, (quiet, busy)
    assert 1 <= blas_threads_for_idle() <= n
