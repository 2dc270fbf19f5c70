"""Vision stages, ms/frame at 640x480 and 1280x720: colour filter, background models, blobs,
window detector (whole pipeline), person detectors. Our blob finder vs the course slides'
recursive flood fill in pure Python (here an explicit-stack version, since recursion overflows)
and vs the bare ``cv2.connectedComponentsWithStats`` it wraps."""

from __future__ import annotations

import time

import cv2
import numpy as np

from robopercept.detect.person import HaarDetector, HogPersonDetector
from robopercept.detect.window import WindowDetector
from robopercept.pipelines.drone import simulated_flyby
from robopercept.vision.background import BackgroundModel
from robopercept.vision.blobs import find_blobs
from robopercept.vision.color import HsvRange, hsv_mask


def ms(fn, repeat: int = 5) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t) / repeat * 1e3


def flood_fill_blobs(mask: np.ndarray) -> list[tuple[int, int, int, int, int]]:
    """The slides' algorithm: visit every pixel, grow each unvisited foreground pixel's region."""
    h, w = mask.shape
    seen = np.zeros_like(mask, dtype=bool)
    out = []
    m = mask.tolist()
    for y in range(h):
        for x in range(w):
            if m[y][x] and not seen[y, x]:
                stack, n, x0, y0, x1, y1 = [(y, x)], 0, x, y, x, y
                seen[y, x] = True
                while stack:
                    cy, cx = stack.pop()
                    n += 1
                    x0, y0, x1, y1 = min(x0, cx), min(y0, cy), max(x1, cx), max(y1, cy)
                    for ny, nx in ((cy + 1, cx), (cy - 1, cx), (cy, cx + 1), (cy, cx - 1)):
                        if 0 <= ny < h and 0 <= nx < w and m[ny][nx] and not seen[ny, nx]:
                            seen[ny, nx] = True
                            stack.append((ny, nx))
                out.append((x0, y0, x1, y1, n))
    return out


def main() -> None:
    _, frames = simulated_flyby(3)
    base = [f.frame.image for f in frames][1]
    print(f"{'stage':<34}{'640x480 [ms]':>14}{'1280x720 [ms]':>15}")
    sizes = [(640, 480), (1280, 720)]
    imgs = [cv2.resize(base, s) for s in sizes]
    rng = HsvRange(100, 130, 40, 255, 20, 255)
    stages = {
        "hsv colour mask": lambda im: hsv_mask(im, rng),
        "background mog2 (apply)": None,
        "background median n=15": None,
        "blobs (find_blobs)": lambda im: find_blobs(hsv_mask(im, rng)),
        "window detector (whole)": lambda im: WindowDetector().detect(im),
        "HOG people detector": lambda im: HogPersonDetector().detect(im),
        "Haar full-body cascade": lambda im: HaarDetector("fullbody").detect(im),
    }
    for name, fn in stages.items():
        row = []
        for im in imgs:
            if name.startswith("background"):
                model = BackgroundModel("mog2" if "mog2" in name else "median", n=15)
                for _ in range(5):
                    model.apply(im)
                row.append(ms(lambda m=model, i=im: m.apply(i)))
            else:
                row.append(ms(lambda f=fn, i=im: f(i), repeat=3))
        print(f"{name:<34}{row[0]:>14.2f}{row[1]:>15.2f}")
    mask = hsv_mask(imgs[0], rng)
    t_ours = ms(lambda: find_blobs(mask), repeat=50)
    t_cc = ms(lambda: cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8), 50)
    t_ff = ms(lambda: flood_fill_blobs(mask), repeat=1)
    print(
        f"\nblobs on a 640x480 mask ({int(mask.sum())} foreground px): ours {t_ours:.2f} ms, bare "
        f"cv2.connectedComponentsWithStats {t_cc:.2f} ms (ratio {t_ours / t_cc:.2f}x), pure-Python "
        f"flood fill {t_ff:.0f} ms ({t_ff / t_ours:.0f}x slower than ours)"
    )
    # many small blobs: one contour per blob is the floor of the perimeters
    noise = np.random.default_rng(3).random((480, 640)) < 0.004
    noise = cv2.dilate(noise.view(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    t_ours = ms(lambda: find_blobs(noise), repeat=20)
    t_cc = ms(lambda: cv2.connectedComponentsWithStats(noise.view(np.uint8), connectivity=8), 20)
    print(
        f"blobs on a 640x480 mask of {len(find_blobs(noise))} small blobs: ours {t_ours:.2f} ms, "
        f"bare call {t_cc:.2f} ms (ratio {t_ours / t_cc:.2f}x)"
    )


if __name__ == "__main__":
    main()
