"""The store's products for recognition: names, dimmed lighting, rendered views and their truth."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.errors import InvalidInputError
from robopercept.sim.products import (
    dimmed,
    front_face_centre_truth,
    front_normal,
    product_boxes,
    product_classes,
    product_names,
    product_views,
)
from robopercept.sim.world import load_scenario


@pytest.fixture(scope="module")
def store():
    return load_scenario("store")


def test_names_classes_and_faces(store):
    names = product_names(store)
    assert len(names) == 11 and names[0] == "red" and "red-2" in names
    assert product_classes(store) == ["red", "green", "blue", "yellow", "orange", "purple", "cyan"]
    for b in product_boxes(store):  # every product faces the aisle, away from its shelf
        n = front_normal(store, b)
        face = front_face_centre_truth(store, b)
        assert abs(abs(n[1]) - 1) < 1e-12
        assert store.clearance((face + 0.3 * n)[None])[0] > 0.25


def test_dimmed_scales_every_light_and_keeps_the_world(store):
    d = dimmed(store, 0.2)
    lv = store.light_level(np.array([[1.0, 1.0], [9.0, 9.0], [50.0, 50.0]]))
    np.testing.assert_allclose(
        d.light_level(np.array([[1.0, 1.0], [9.0, 9.0], [50.0, 50.0]])), 0.2 * lv
    )
    assert store.lights[0].level == 1.05  # the original is untouched
    with pytest.raises(InvalidInputError, match="level"):
        dimmed(store, 0.0)


def test_views_aim_at_every_product_and_truth_matches_the_masks(store):
    views = product_views(store, 11, lighting=(1.0, 0.3), seed=5, min_product_px=300)
    assert len(views) == 22 and {v.lighting for v in views} == {1.0, 0.3}
    for a, b in zip(views[:11], views[11:], strict=True):  # same poses, darker image
        np.testing.assert_array_equal(a.product, b.product)
        assert b.image.mean() < 0.5 * a.image.mean()
    classes = product_classes(store)
    seen = set()
    for v in views[:11]:
        t = v.truth(store, classes)
        cm = v.class_map(store, classes)
        for box, c, p, ign in zip(t.xyxy, t.class_id, t.product, t.ignore, strict=True):
            if p < 0:
                assert ign and c == -1
                continue
            ys, xs = np.nonzero(v.product == p + 1)
            np.testing.assert_array_equal(box, [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
            assert np.all(cm[ys, xs] == c + 1)
            assert classes[c] == product_names(store)[p].split("-")[0]
            seen.add(int(p))
        assert not (v.ignore & (v.product > 0)).any()
    assert len(seen) >= 10  # aiming at each product in turn shows (nearly) all of them


def test_bad_requests(store, tmp_path):
    with pytest.raises(InvalidInputError, match="n:"):
        product_views(store, 0)
    w = tmp_path / "w.yaml"
    w.write_text("name: empty\nwalls:\n  - {points: [[0, 0], [5, 0], [5, 5], [0, 0]]}\n")
    from robopercept.sim.world import load_world

    with pytest.raises(InvalidInputError, match="product"):
        product_views(load_world(w), 2)
