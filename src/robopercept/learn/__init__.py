"""Learned components with the scikit-learn estimator contract."""

from robopercept.learn.gp import GaussianProcessRegressor, SparseGPRegressor

__all__ = ["GaussianProcessRegressor", "SparseGPRegressor"]
