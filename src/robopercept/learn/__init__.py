"""Learned components with the scikit-learn estimator contract."""

from robopercept.learn.gp import GaussianProcessRegressor, SparseGPRegressor
from robopercept.learn.push_threshold import PushThreshold, SlipDetector

__all__ = ["GaussianProcessRegressor", "PushThreshold", "SlipDetector", "SparseGPRegressor"]
