"""Rigid-body geometry: SE(2), SO(3), SE(3) and angle helpers."""

from robopercept.geometry.angles import angle_diff, circular_mean, wrap_angle
from robopercept.geometry.se2 import SE2
from robopercept.geometry.se3 import SE3
from robopercept.geometry.so3 import SO3

__all__ = ["SE2", "SE3", "SO3", "angle_diff", "circular_mean", "wrap_angle"]
