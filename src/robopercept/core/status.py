"""``Status``: the one vocabulary for results that can fail numerically (DESIGN.md section 8).

A ``StrEnum``, so a status compares equal to its string (``Status.OK == "ok"``) and serialises
to JSON as that string.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Status"]


class Status(StrEnum):
    """Health of one numerical result (a filter update, a fit, a calibration, a SLAM run)."""

    #: the result is usable as computed
    OK = "ok"
    #: usable, but a covariance had to be repaired (eigenvalues clipped) to stay positive definite
    REPAIRED_COVARIANCE = "repaired_covariance"
    #: a measurement was rejected by the innovation gate; state unchanged
    GATED = "gated"
    #: a measurement contained NaN/Inf and was skipped; state unchanged
    SKIPPED_NONFINITE = "skipped_nonfinite"
    #: the innovation covariance was not positive definite; state unchanged
    SINGULAR_INNOVATION = "singular_innovation"
    #: every particle had zero likelihood: the measurement was ignored, weights unchanged
    ALL_ZERO_LIKELIHOOD = "all_zero_likelihood"
    #: a posterior covariance was not positive definite (and was not repaired)
    NOT_PD = "not_pd"
    #: the input does not constrain the result (too few views, collinear points, ...)
    DEGENERATE = "degenerate"
    #: computed, but the quality checks say it should not be trusted
    QUESTIONABLE = "questionable"
    #: the start or goal lies inside an obstacle (planning), so nothing was searched
    BLOCKED = "blocked"
    #: the goal cannot be reached: no collision-free path exists, or an IK target is out of reach
    UNREACHABLE = "unreachable"
    #: no usable result
    FAILED = "failed"

    @property
    def usable(self) -> bool:
        """True when the result may be used (``ok``, ``repaired_covariance``, ``questionable``)."""
        return self in (Status.OK, Status.REPAIRED_COVARIANCE, Status.QUESTIONABLE)
