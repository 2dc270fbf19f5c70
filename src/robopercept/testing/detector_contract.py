"""Contract for detectors (:class:`robopercept.types.Detector`): what every detector must do."""

from __future__ import annotations

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.types import Detections, Frame
from robopercept.types.protocols import Detector

__all__ = ["check_detector"]


def check_detector(detector: Detector, image: np.ndarray, blank: np.ndarray | None = None) -> None:
    """Assert the detector contract.

    ``image`` should contain detections, ``blank`` should not (default: a mid-grey image of the
    same size). Checked:

    - a :class:`Frame` and its bare image give the same result; ``detector(frame)`` equals
      ``detector.detect(frame)``;
    - the result is :class:`Detections` with finite boxes inside the image and finite scores;
    - an empty result has the same ``data`` columns (and trailing shapes) as a full one, so the
      two concatenate;
    - NaN-free garbage inputs (a wrong dtype, a 1-D array, an empty image) raise
      :class:`~robopercept.errors.InvalidInputError`.
    """
    assert isinstance(detector, Detector), f"{type(detector).__name__} is not a Detector"
    frame = Frame(image)
    full = detector.detect(frame)
    assert isinstance(full, Detections), f"detect returned {type(full).__name__}"
    again = detector(image) if callable(detector) else detector.detect(image)
    np.testing.assert_array_equal(again.xyxy, full.xyxy)
    h, w = image.shape[:2]
    assert np.all(np.isfinite(full.xyxy)) and np.all(np.isfinite(full.score))
    assert np.all(full.xyxy[:, :2] >= -1e-6) and np.all(full.xyxy[:, 2] <= w + 1e-6)
    assert np.all(full.xyxy[:, 3] <= h + 1e-6)
    assert len(full) > 0, "the contract image must contain detections"
    blank = np.full_like(image, 128) if blank is None else blank
    empty = detector.detect(Frame(blank))
    assert len(empty) == 0, f"{len(empty)} detections on the blank image"
    assert set(empty.data) == set(full.data), (
        f"empty result has data columns {sorted(empty.data)}, a full one {sorted(full.data)}"
    )
    for k, v in full.data.items():
        assert empty.data[k].shape[1:] == v.shape[1:], f"data[{k!r}] trailing shape differs"
    assert (empty.polygon is None) == (full.polygon is None), "polygon set in only one of them"
    both = Detections.concat([empty, full, empty])
    assert len(both) == len(full)
    for bad in (image.astype(np.float64), image.reshape(-1), image[:0]):
        try:
            detector.detect(bad)
        except InvalidInputError:
            continue
        raise AssertionError(f"no InvalidInputError for an input of shape {bad.shape}, {bad.dtype}")
