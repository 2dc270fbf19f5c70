"""Product recognition speed, same process, same machine: each fitted pixel classifier applied
to a whole rendered store view by our 64^3 colour lookup vs scikit-learn's own ``predict`` on
every pixel (the way the course scripts do it), beside the HSV-threshold classifier and bare
``cv2.inRange`` (the floor: one range, no classification)."""

from __future__ import annotations

import time

from robopercept.learn.pixel_classifier import MODELS, PixelClassifier, labelled_pixels
from robopercept.sim.products import product_classes, product_views
from robopercept.sim.world import load_scenario
from robopercept.vision.color import HsvClassifier


def _best(fn, n: int = 5) -> float:
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def main() -> None:
    import cv2

    world = load_scenario("store")
    classes = product_classes(world)
    views = product_views(world, 8, seed=1, min_product_px=300)
    x, y = labelled_pixels(
        [v.image for v in views],
        [v.class_map(world, classes) for v in views],
        [v.ignore for v in views],
    )
    img = cv2.resize(views[0].image, (640, 480), interpolation=cv2.INTER_LINEAR)
    blurred = cv2.GaussianBlur(img, (5, 5), 0)
    print(
        f"per 640x480 image (best of 5), {len(x)} training pixels, {len(classes)} classes + background"
    )
    print(f"{'classifier':10s} {'fit s':>7s} {'lookup ms':>10s} {'sklearn ms':>11s} {'ratio':>7s}")
    for name in MODELS:
        t0 = time.perf_counter()
        clf = PixelClassifier(name).fit(x, y)
        fit = time.perf_counter() - t0
        lut = _best(lambda clf=clf: clf.predict_image(img))
        n = 1 if name in ("svm", "knn") else 3  # seconds per call for these two
        direct = _best(lambda clf=clf: clf.predict_pixels(blurred.reshape(-1, 3)), n)
        print(f"{name:10s} {fit:7.2f} {lut * 1e3:10.2f} {direct * 1e3:11.1f} {direct / lut:6.0f}x")
    hsv = HsvClassifier().fit(x, y)
    t_hsv = _best(lambda: hsv.predict_image(img))
    r = next(iter(hsv.ranges_.values()))
    hsv_img = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    t_in = _best(
        lambda: cv2.inRange(hsv_img, (r.hue_lo, r.sat_lo, r.val_lo), (179, r.sat_hi, r.val_hi))
    )
    print(f"{'hsv':10s} {'':7s} {t_hsv * 1e3:10.2f}   (7 ranges, blur, nearest-hue tie break)")
    print(
        f"{'inRange':10s} {'':7s} {t_in * 1e3:10.2f}   (cv2.inRange, one range, no blur: the floor)"
    )


if __name__ == "__main__":
    main()
