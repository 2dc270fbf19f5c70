"""Bayesian filters as pure functions over batches, plus thin stateful wrappers."""

from robopercept.filters.ekf import ExtendedKalmanFilter, ekf_predict, ekf_update
from robopercept.filters.gaussian import UpdateResult, ensure_pd
from robopercept.filters.kalman import KalmanFilter, kf_predict, kf_update
from robopercept.filters.particle import (
    ParticleFilter,
    effective_sample_size,
    pf_update,
    resample,
    roughen,
)
from robopercept.filters.ukf import MerweSigmaPoints, UnscentedKalmanFilter, ukf_predict, ukf_update

__all__ = [
    "ExtendedKalmanFilter",
    "KalmanFilter",
    "MerweSigmaPoints",
    "ParticleFilter",
    "UnscentedKalmanFilter",
    "UpdateResult",
    "effective_sample_size",
    "ekf_predict",
    "ekf_update",
    "ensure_pd",
    "kf_predict",
    "kf_update",
    "pf_update",
    "resample",
    "roughen",
    "ukf_predict",
    "ukf_update",
]
