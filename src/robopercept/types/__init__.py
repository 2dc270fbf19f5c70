"""The shared currency between stages (DESIGN.md section 2) and the plug-in protocols."""

from robopercept.types.detections import Detections, Tracks
from robopercept.types.frame import Frame
from robopercept.types.gaussian import Gaussian, ParticleSet
from robopercept.types.gridmap import GridMap
from robopercept.types.landmarks import Landmarks
from robopercept.types.pose import PoseWithCovariance
from robopercept.types.protocols import CameraModel, Detector, MeasurementModel, MotionModel
from robopercept.types.scan import RangeScan
from robopercept.types.trajectory import Trajectory

__all__ = [
    "CameraModel",
    "Detections",
    "Detector",
    "Frame",
    "Gaussian",
    "GridMap",
    "Landmarks",
    "MeasurementModel",
    "MotionModel",
    "ParticleSet",
    "PoseWithCovariance",
    "RangeScan",
    "Tracks",
    "Trajectory",
]
