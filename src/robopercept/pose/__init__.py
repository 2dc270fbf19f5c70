"""Object pose from images: planar PnP (IPPE) with disambiguation, refinement and covariance."""

from robopercept.pose.planar import PnPResult, planar_pose, rectangle_corners, rectangle_pose

__all__ = ["PnPResult", "planar_pose", "rectangle_corners", "rectangle_pose"]
