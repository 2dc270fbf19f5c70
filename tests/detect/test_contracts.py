"""Every detector passes the detector contract (robopercept.testing.check_detector)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.detect.colorblobs import ColorBlobDetector
from robopercept.detect.person import HaarDetector, HogPersonDetector
from robopercept.detect.window import WindowDetector
from robopercept.testing import check_detector


def test_colour_blobs_contract() -> None:
    from robopercept.sim.crossing import make_crossing_sequence

    img = make_crossing_sequence(n_objects=3, n_frames=10, seed=0).render(3)[0]
    check_detector(ColorBlobDetector(), img)
    # a grey image is documented to give no blobs (no saturated colour), with the columns
    e = ColorBlobDetector().detect(np.zeros((40, 40), np.uint8))
    assert len(e) == 0 and set(e.data) == {"area", "hue_bin"}


def test_window_contract() -> None:
    from robopercept.pipelines.drone import simulated_flyby

    _, frames = simulated_flyby(1)
    check_detector(WindowDetector(), next(iter(frames)).frame.image)


@pytest.mark.parametrize(
    "det", [HogPersonDetector(upscale=2.0, hit_threshold=-0.5), HaarDetector()]
)
def test_person_detector_contract(det) -> None:
    d = need_dataset("coco_person_subset") / "images"
    for f in sorted(d.glob("*.jpg")):
        img = cv2.imread(str(f))
        if len(det.detect(img)):
            check_detector(det, img)
            return
    pytest.fail("no image with a detection")
