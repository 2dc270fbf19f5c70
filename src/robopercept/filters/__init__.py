"""Bayesian filters as pure functions over batches, plus thin stateful wrappers."""

from robopercept.filters.kalman import kf_predict, kf_update

__all__ = ["kf_predict", "kf_update"]
