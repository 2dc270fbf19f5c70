import numpy as np
import pytest

from robopercept import errors
from robopercept.core import atomic_write_json, atomic_write_text, make_rng, require
from robopercept.core.errors import (
    DatasetFormatError,
    InvalidInputError,
    MissingExtraError,
    ShapeError,
)


def test_hierarchy():
    assert issubclass(errors.ShapeError, ValueError)
    assert issubclass(errors.InvalidInputError, errors.RoboperceptError)
    assert issubclass(errors.MissingExtraError, ImportError)
    for name in ("CalibrationError", "SensorError", "ModelFileError", "DatasetFormatError"):
        assert issubclass(getattr(errors, name), errors.RoboperceptError)


def test_dataset_error_names_file_and_line():
    e = DatasetFormatError("bad value", "a/b.csv", 12)
    assert str(e) == "a/b.csv:12: bad value"
    assert e.line == 12


def test_missing_extra_hint():
    with pytest.raises(MissingExtraError, match=r"pip install 'robopercept\[dnn\]'"):
        require("surely_not_a_module_xyz", "dnn", "ONNX detection")
    assert require("numpy", "core") is np


def test_atomic_write_replaces_only_on_success(tmp_path):
    p = tmp_path / "x.json"
    atomic_write_text(p, "old")
    with pytest.raises(ValueError):
        atomic_write_json(p, {"a": float("nan")})  # JSON has no NaN: must not clobber the old file
    assert p.read_text() == "old"
    assert list(tmp_path.iterdir()) == [p]  # no temp file left behind
    atomic_write_json(p, {"a": 1})
    assert p.read_text().strip() == '{\n  "a": 1\n}'


def test_rng_reproducible():
    assert make_rng(3).random() == make_rng(3).random()
    g = np.random.default_rng(1)
    assert make_rng(g) is g


def test_shape_error_message():
    from robopercept.core.validate import as_points

    with pytest.raises(ShapeError, match=r"uv: expected shape \(\*, 2\), got \(3, 3\)"):
        as_points(np.zeros((3, 3)), "uv", 2)
    with pytest.raises(
        InvalidInputError, match=r"expected finite values, got NaN at index \(1, 0\)"
    ):
        as_points([[0, 0], [np.nan, 1]], "uv", 2)
