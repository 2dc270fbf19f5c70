"""Camera models: pinhole with Brown–Conrady distortion, calibration file I/O."""

from robopercept.camera.pinhole import PinholeCamera
from robopercept.camera.yaml_io import camera_from_dict, load_camera, save_camera

__all__ = ["PinholeCamera", "camera_from_dict", "load_camera", "save_camera"]
