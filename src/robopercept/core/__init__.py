"""Errors, validation, seeded RNG and atomic output: no domain types."""

from robopercept.core.atomic import (
    atomic_open,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
)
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
from robopercept.core.extras import require
from robopercept.core.rng import make_rng
from robopercept.core.status import Status

__all__ = [
    "CalibrationError",
    "DatasetFormatError",
    "InvalidInputError",
    "MissingExtraError",
    "ModelFileError",
    "RoboperceptError",
    "SensorError",
    "ShapeError",
    "Status",
    "atomic_open",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_write_text",
    "make_rng",
    "require",
]
