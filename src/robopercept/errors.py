"""Public home of robopercept's exceptions (defined in :mod:`robopercept.core.errors`)."""

from robopercept.core.errors import (
    CalibrationError,
    DatasetFormatError,
    InvalidInputError,
    MissingExtraError,
    ModelFileError,
    RoboperceptError,
    SensorError,
    ShapeError,
)

__all__ = [
    "CalibrationError",
    "DatasetFormatError",
    "InvalidInputError",
    "MissingExtraError",
    "ModelFileError",
    "RoboperceptError",
    "SensorError",
    "ShapeError",
]
