"""The colour-blob detector equals segmenting every hue bin on the whole image (each bin here is
labelled inside its pixels' box, without OpenCV's statistics pass), in its documented order."""

import cv2
import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.detect import ColorBlobDetector
from robopercept.sim.crossing import make_crossing_sequence


def _reference(det: ColorBlobDetector, image: np.ndarray):
    """One full-image opening and labelling per hue bin (the detector's definition)."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    sat = (hsv[..., 1] >= det.min_saturation) & (hsv[..., 2] >= det.min_value)
    hue_bin = (
        ((hsv[..., 0].astype(np.int32) + 180 // (2 * det.hue_bins)) % 180) * det.hue_bins // 180
    )
    kernel = np.ones((2 * det.open_px + 1,) * 2, np.uint8)
    rows, masks = [], []
    for b in np.unique(hue_bin[sat]):
        mask = (sat & (hue_bin == b)).astype(np.uint8)
        if det.open_px:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        _, cc, st, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        for k in range(1, len(st)):
            x, y, w, h, a = st[k]
            if a >= det.min_area:
                rows.append((b, y, x, x + w, y + h, a))
                masks.append(cc == k)
    order = sorted(range(len(rows)), key=lambda i: rows[i][:3])
    return [rows[i] for i in order], [masks[i] for i in order]


def _scene(seed: int) -> np.ndarray:
    """Touching discs of neighbouring hues, reds on both sides of the hue wrap, a ring around a
    disc of the same colour, shapes on the border, speckle."""
    rng = np.random.default_rng(seed)
    img = np.full((240, 320, 3), 40, np.uint8)
    for _ in range(25):
        hue = int(rng.integers(0, 180))
        colour = cv2.cvtColor(np.uint8([[[hue, 220, 200]]]), cv2.COLOR_HSV2BGR)[0, 0].tolist()
        c = (int(rng.integers(-10, 330)), int(rng.integers(-10, 250)))
        cv2.circle(img, c, int(rng.integers(3, 40)), colour, int(rng.choice([-1, 3])))
    for hue, x in ((178, 60), (2, 100)):  # one red object drawn with hues 178 and 2
        colour = cv2.cvtColor(np.uint8([[[hue, 230, 220]]]), cv2.COLOR_HSV2BGR)[0, 0].tolist()
        cv2.rectangle(img, (x, 100), (x + 40, 160), colour, -1)
    speckle = rng.random(img.shape[:2]) < 0.02
    img[speckle] = rng.integers(0, 256, (int(speckle.sum()), 3))
    return img


def _strips() -> np.ndarray:
    """Thin strips on the left and top edges of their hue's pixels: opening removes them only if
    the box a bin is labelled in reaches far enough past those edges."""
    img = np.full((120, 160, 3), 40, np.uint8)
    for hue, w, x in ((45, 2, 20), (135, 4, 90)):
        colour = cv2.cvtColor(np.uint8([[[hue, 230, 220]]]), cv2.COLOR_HSV2BGR)[0, 0].tolist()
        img[30:80, x : x + w] = colour
        img[28 : 28 + w, x + 4 : x + 50] = colour
        cv2.circle(img, (x + 30, 60), 12, colour, -1)
    return img


@pytest.mark.parametrize(
    "kw",
    [{}, {"open_px": 0}, {"open_px": 2, "hue_bins": 7, "masks": True}, {"min_area": 5}],
)
def test_equals_every_bin_on_the_whole_image(kw):
    det = ColorBlobDetector(**kw)
    seq = make_crossing_sequence(n_objects=6, n_frames=20, seed=1)
    images = [seq.render(k)[0] for k in (0, 7, 19)] + [_scene(s) for s in range(4)] + [_strips()]
    total = 0
    for img in images:
        d = det(img)
        rows, masks = _reference(det, img)
        assert len(d) == len(rows)
        total += len(d)
        if rows:
            b, y, x, x1, y1, a = (np.array(c) for c in zip(*rows, strict=True))
            np.testing.assert_array_equal(d.data["hue_bin"], b)
            np.testing.assert_array_equal(d.xyxy, np.column_stack([x, y, x1, y1]))
            np.testing.assert_array_equal(d.data["area"], a)
            if det.masks:
                np.testing.assert_array_equal(d.mask, np.stack(masks))
    assert total > 60


def test_hue_bins_out_of_range_are_refused():
    for bad in (0, 181):
        with pytest.raises(InvalidInputError, match="hue_bins"):
            ColorBlobDetector(hue_bins=bad)
