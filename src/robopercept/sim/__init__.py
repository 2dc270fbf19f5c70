"""Simulator: robot motion, odometry and range sensors with exact ground truth.

This first part holds the physics that every scenario uses (ray casting, unicycle motion, the
odometry noise model, the 2-D laser); worlds from YAML, cameras and the 3-D renderer build on it.
"""

from robopercept.sim.motion import odometry_from_poses, sample_odometry, unicycle_step
from robopercept.sim.raycast import cast_rays
from robopercept.sim.sensors import LaserScanner

__all__ = ["LaserScanner", "cast_rays", "odometry_from_poses", "sample_odometry", "unicycle_step"]
