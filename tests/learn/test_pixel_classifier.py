"""Pixel colour classifiers: the lookup table equals the model, lighting invariance from
chromaticity, and errors."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.errors import InvalidInputError
from robopercept.learn.pixel_classifier import (
    MODELS,
    PixelClassifier,
    colour_features,
    labelled_pixels,
)

RED, GREEN, GREY = (30, 30, 220), (40, 160, 30), (128, 128, 128)  # BGR


def _scene(rng, level=1.0, n=64):
    """A grey image with a red and a green square at brightness ``level``, noise 2."""
    img = np.empty((n, n, 3))
    img[:] = GREY
    lab = np.zeros((n, n), np.int64)
    img[8:30, 8:30], lab[8:30, 8:30] = RED, 1
    img[34:56, 30:60], lab[34:56, 30:60] = GREEN, 2
    img = np.clip(img * level + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8)
    return img, lab


@pytest.fixture(scope="module")
def training():
    rng = np.random.default_rng(0)
    views = [_scene(rng, lv) for lv in (1.0, 0.6, 0.3) for _ in range(2)]
    return labelled_pixels([v[0] for v in views], [v[1] for v in views], per_class=600)


@pytest.mark.parametrize("model", MODELS)
def test_every_model_classifies_unseen_lighting_and_the_table_equals_the_model(model, training):
    clf = PixelClassifier(model).fit(*training)
    rng = np.random.default_rng(1)
    for level in (1.1, 0.45, 0.22):  # none of these levels was trained on
        img, lab = _scene(rng, level)
        pred = clf.predict_image(img)
        assert pred.dtype == np.uint8 and pred.shape == lab.shape
        inner = np.zeros_like(lab, bool)  # away from edges (blur mixes colours there)
        inner[3:-3, 3:-3] = True
        import cv2

        edge = (
            cv2.morphologyEx(lab.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((7, 7), np.uint8))
            > 0
        )
        ok = inner & ~edge
        assert np.mean(pred[ok] == lab[ok]) > 0.99, (model, level)
    # the lookup (64^3 square-root lattice) agrees with the model on real pixels
    blurred = __import__("cv2").GaussianBlur(img, (5, 5), 0).reshape(-1, 3)
    direct = clf.predict_pixels(blurred)
    assert np.mean(direct == clf.predict_image(img).ravel()) > 0.98


def test_features_are_brightness_normalised():
    f = colour_features(np.array([[20, 40, 200], [10, 20, 100]]))
    np.testing.assert_allclose(f[0, :3], f[1, :3], atol=0.01)  # chromaticity ~ equal
    assert f[0, 5] > f[1, 5]  # value differs
    with pytest.raises(InvalidInputError, match="N, 3"):
        colour_features(np.zeros((4, 2)))


def test_labelled_pixels_caps_classes_and_skips_edges_and_ignore():
    rng = np.random.default_rng(0)
    img, lab = _scene(rng)
    ign = np.zeros_like(lab, bool)
    ign[34:56, 30:45] = True
    _x, y = labelled_pixels([img], [lab], [ign], per_class=50, background_factor=2.0)
    counts = np.bincount(y)
    assert counts[0] == 100 and counts[1] == 50 and counts[2] == 50
    _x, y = labelled_pixels([img], [lab], [ign], per_class=10**6, erode=1)
    assert np.sum(y == 1) == 20 * 20  # 22x22 square minus a 1-px border
    assert np.sum(y == 2) == 20 * 14  # the ignored left half is gone too
    with pytest.raises(InvalidInputError, match="labels\\[0\\]"):
        labelled_pixels([img], [lab[:-1]])
    with pytest.raises(InvalidInputError, match="equal non-empty"):
        labelled_pixels([img], [])


def test_errors_name_the_problem():
    with pytest.raises(InvalidInputError, match="model"):
        PixelClassifier("cnn")
    with pytest.raises(InvalidInputError, match="blur"):
        PixelClassifier(blur=4)
    clf = PixelClassifier()
    with pytest.raises(InvalidInputError, match="fit"):
        clf.predict_image(np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(InvalidInputError, match="two classes"):
        clf.fit(np.zeros((5, 3), np.uint8), np.zeros(5, np.int64))
    with pytest.raises(InvalidInputError, match=r"0\.\.254"):
        clf.fit(np.zeros((5, 3), np.uint8), np.array([0, 1, 2, 300, 1]))
    with pytest.raises(InvalidInputError, match="N, 3"):
        clf.fit(np.zeros((5, 2), np.uint8), np.array([0, 1, 0, 1, 0]))
    clf.fit(np.array([[0, 0, 200], [200, 0, 0]] * 5, np.uint8), np.array([1, 2] * 5))
    with pytest.raises(InvalidInputError, match="BGR"):
        clf.predict_image(np.zeros((8, 8), np.uint8))
