"""Camera calibration from chessboards, and synthetic boards with ground truth."""

from robopercept.calib.chessboard import (
    BoardDetection,
    CalibrationResult,
    calibrate_chessboard,
    calibrate_from_points,
    detect_board,
    parse_board,
    resolve_images,
)
from robopercept.calib.synthetic import (
    SyntheticBoardViews,
    board_object_points,
    default_camera,
    render_board,
    render_board_views,
)
from robopercept.calib.video import board_view_params, calibrate_video, select_views

__all__ = [
    "BoardDetection",
    "CalibrationResult",
    "SyntheticBoardViews",
    "board_object_points",
    "board_view_params",
    "calibrate_chessboard",
    "calibrate_from_points",
    "calibrate_video",
    "default_camera",
    "detect_board",
    "parse_board",
    "render_board",
    "render_board_views",
    "resolve_images",
    "select_views",
]
