"""Exception hierarchy shared by every robopercept module.

Messages name the argument, what was expected, what arrived and, where useful, a hint.
"""

from __future__ import annotations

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


class RoboperceptError(Exception):
    """Base class of every error robopercept raises on purpose."""


class InvalidInputError(RoboperceptError, ValueError):
    """An argument has the wrong value, dtype or content (NaN, empty, out of range, ...)."""


class ShapeError(InvalidInputError):
    """An array argument has the wrong shape."""


class DatasetFormatError(RoboperceptError, ValueError):
    """A file does not follow its format; the message names the file and, if known, the line."""

    def __init__(self, message: str, path: object = None, line: int | None = None) -> None:
        where = ""
        if path is not None:
            where = f"{path}" + (f":{line}" if line is not None else "") + ": "
        super().__init__(where + message)
        self.path = path
        self.line = line


class CalibrationError(RoboperceptError):
    """Calibration could not produce a camera (no usable views, degenerate geometry, ...)."""


class SensorError(RoboperceptError):
    """A sensor reading is stale, faulty or out of its valid range."""


class ModelFileError(RoboperceptError):
    """A model file is missing, unreadable or in a format this installation cannot load."""


class MissingExtraError(RoboperceptError, ImportError):
    """An optional dependency is not installed; the message says which extra brings it."""

    def __init__(self, package: str, extra: str, feature: str = "") -> None:
        what = f" (needed for {feature})" if feature else ""
        super().__init__(
            f"optional package {package!r} is not installed{what}; "
            f"install it with: pip install 'robopercept[{extra}]'"
        )
        self.package = package
        self.extra = extra
