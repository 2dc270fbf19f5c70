"""Compiled kernels for one small Gaussian-filter step (optional: ``robopercept[fast]``).

A single 3-6 dimensional filter step is ~25 numpy calls of 0.3-1.5 us each: the call overhead,
not the arithmetic, is the cost. With numba installed, :func:`~robopercept.filters.ekf_update`,
:func:`~robopercept.filters.ekf_predict` and :class:`~robopercept.filters.KalmanFilter` run the
whole covariance algebra (Joseph form, symmetrisation, Cholesky-based inverse, NIS, gate,
positive-definiteness check) in one compiled call for states up to :data:`MAX_DIM`; the numpy
path is used otherwise and gives the same results to round-off (tested). Set
``ROBOPERCEPT_NO_NUMBA=1`` to force the numpy path. Kernels compile on first use (about a
second each) and are cached on disk by numba.
"""

from __future__ import annotations

import os
from typing import Any

from robopercept.core.extras import available, require
from robopercept.core.status import Status

# and, built on first use when numba is installed: predict_cov(_checked), update_step, kf_predict_step,
# kf_update_step, KernelTypeError (numba's typing error: an argument type the kernels reject)
__all__ = ["AVAILABLE", "MAX_DIM", "STATUS"]

#: largest state dimension the compiled path takes: beyond it BLAS products win (predict +
#: update with a 2-D measurement, compiled vs numpy: 7 vs 29 us at 4, 24 vs 35 at 16, 44 vs 33
#: at 24 on the 2-core reference machine)
MAX_DIM = 16
#: kernel status codes -> the statuses of :mod:`robopercept.filters.gaussian`
STATUS = (
    Status.OK,
    Status.SINGULAR_INNOVATION,
    Status.GATED,
    Status.NOT_PD,
    Status.SKIPPED_NONFINITE,
)

_KERNELS = (
    "predict_cov",
    "predict_cov_checked",
    "update_step",
    "kf_predict_step",
    "kf_update_step",
    "prediction_ok",
    "KernelTypeError",
)

AVAILABLE = os.environ.get("ROBOPERCEPT_NO_NUMBA", "") in ("", "0") and available("numba")


def __getattr__(name: str) -> Any:
    # numba costs ~0.25 s to import: build the kernels on first use, not at import
    if name in _KERNELS:
        _build()
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _build() -> None:
    numba = require("numba", "fast", "compiled filter kernels")

    from robopercept.filters import _kernels as k

    globals().update(
        predict_cov=k.predict_cov,
        predict_cov_checked=k.predict_cov_checked,
        update_step=k.update,
        kf_predict_step=k.kf_predict,
        kf_update_step=k.kf_update,
        prediction_ok=k.prediction_ok,
        KernelTypeError=numba.core.errors.TypingError,
    )
