"""Camera calibration files: ROS ``camera_info`` YAML (read/write) and OpenCV FileStorage YAML (read).

``load_camera`` detects the format. Errors name the file and, where the YAML parser knows it,
the line.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from robopercept.camera.fisheye import FisheyeCamera
from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.atomic import atomic_write_text
from robopercept.core.errors import DatasetFormatError, InvalidInputError, RoboperceptError

__all__ = ["camera_from_dict", "load_camera", "save_camera"]


class _Loader(yaml.SafeLoader):
    """SafeLoader that understands OpenCV's ``!!opencv-matrix`` tag."""


def _opencv_matrix(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    m = loader.construct_mapping(node, deep=True)  # type: ignore[arg-type]
    m["__opencv_matrix__"] = True
    return m


_Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", _opencv_matrix)
_Loader.add_constructor("tag:yaml.org,2002:opencv-nd-matrix", _opencv_matrix)

_K_KEYS = ("camera_matrix", "cameraMatrix", "K", "intrinsics", "camera_matrix_left")
_D_KEYS = ("distortion_coefficients", "dist_coeffs", "distCoeffs", "distortion_coeffs", "D", "dist")
_W_KEYS = ("image_width", "imageWidth", "width")
_H_KEYS = ("image_height", "imageHeight", "height")


def _matrix(value: Any, key: str, path: object) -> np.ndarray:
    """Matrix from an OpenCV/ROS ``{rows, cols, data}`` mapping or a (nested) list."""
    if isinstance(value, dict):
        if "data" not in value:
            raise DatasetFormatError(f"{key!r} has no 'data' entry", path)
        data = np.asarray(value["data"], dtype=np.float64).ravel()
        rows, cols = value.get("rows"), value.get("cols")
        if rows is not None and cols is not None:
            if int(rows) * int(cols) != data.size:
                raise DatasetFormatError(
                    f"{key!r}: rows x cols = {rows}x{cols} but data has {data.size} values", path
                )
            return data.reshape(int(rows), int(cols))
        return data
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DatasetFormatError(f"{key!r}: expected a matrix, got {value!r}", path) from None


def _first(d: dict[str, Any], keys: tuple[str, ...]) -> tuple[str, Any] | None:
    for k in keys:
        if k in d:
            return k, d[k]
    return None


def camera_from_dict(d: dict[str, Any], path: object = "<dict>") -> PinholeCamera | FisheyeCamera:
    """Build a camera from a parsed ROS ``camera_info`` or OpenCV calibration mapping."""
    if not isinstance(d, dict):
        raise DatasetFormatError(
            f"expected a YAML mapping of calibration keys, got {type(d).__name__}", path
        )
    kk = _first(d, _K_KEYS)
    if kk is None:
        raise DatasetFormatError(
            f"no camera matrix (looked for {', '.join(_K_KEYS)}); keys present: {sorted(d)}", path
        )
    K = _matrix(kk[1], kk[0], path)
    if K.size != 9:
        raise DatasetFormatError(f"{kk[0]!r}: expected 9 values (3x3), got {K.size}", path)
    K = K.reshape(3, 3)
    model = str(d.get("distortion_model", "plumb_bob"))
    if model not in ("plumb_bob", "rational_polynomial", "radtan", "equidistant", "fisheye"):
        raise DatasetFormatError(
            f"distortion_model {model!r} is not supported (plumb_bob, rational_polynomial with k4..k6 = 0, equidistant)",
            path,
        )
    dd = _first(d, _D_KEYS)
    dist = np.zeros(5) if dd is None else _matrix(dd[1], dd[0], path).ravel()
    w = _first(d, _W_KEYS)
    h = _first(d, _H_KEYS)
    if w is None or h is None:
        size_entry = _first(d, ("image_size", "imageSize", "resolution"))
        if size_entry is None:
            raise DatasetFormatError("no image size (image_width/image_height or image_size)", path)
        size = tuple(int(v) for v in np.ravel(_matrix(size_entry[1], size_entry[0], path)))
    else:
        size = (int(w[1]), int(h[1]))
    name = str(d.get("camera_name", Path(str(path)).stem if path != "<dict>" else "camera"))
    try:
        if model in ("equidistant", "fisheye"):
            return FisheyeCamera(K, dist if dd is not None else np.zeros(4), size, name=name)
        return PinholeCamera(K, dist, size, name=name)
    except InvalidInputError as exc:
        raise DatasetFormatError(str(exc), path) from None


def load_camera(path: str | os.PathLike[str]) -> PinholeCamera | FisheyeCamera:
    """Read a ROS ``camera_info`` YAML or an OpenCV FileStorage YAML (``%YAML:1.0``, ``!!opencv-matrix``)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InvalidInputError(f"camera file not found: {p}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetFormatError(f"cannot read as text ({exc})", p) from None
    offset = 0
    # OpenCV 3/4 write "%YAML:1.0" (not valid YAML), OpenCV 5 "%YAML 1.2" (PyYAML knows 1.1):
    # drop the directive, the document itself parses as YAML 1.1
    if text.startswith("%YAML"):
        first_nl = text.find("\n")
        text = text[first_nl + 1 :] if first_nl >= 0 else ""
        offset = 1
    try:
        d = yaml.load(text, Loader=_Loader)
    except yaml.MarkedYAMLError as exc:
        line = exc.problem_mark.line + 1 + offset if exc.problem_mark else None
        raise DatasetFormatError(f"invalid YAML: {exc.problem}", p, line) from None
    except yaml.YAMLError as exc:
        raise DatasetFormatError(f"invalid YAML: {exc}", p) from None
    except (TypeError, ValueError, RecursionError) as exc:  # fuzzing: e.g. a list as a key
        raise DatasetFormatError(f"invalid YAML: {exc}", p) from None
    try:
        return camera_from_dict(d, p)
    except RoboperceptError:
        raise
    except (TypeError, ValueError, OverflowError, KeyError, IndexError) as exc:
        # fuzzing: values of the wrong type deep in the mapping ("rows: s", a string matrix)
        raise DatasetFormatError(f"malformed calibration entry ({exc})", p) from None


def save_camera(camera: PinholeCamera | FisheyeCamera, path: str | os.PathLike[str]) -> Path:
    """Write ``camera`` as ROS ``camera_info`` YAML (atomically)."""
    text = yaml.safe_dump(camera.to_dict(), sort_keys=False, default_flow_style=None)
    return atomic_write_text(path, text)
