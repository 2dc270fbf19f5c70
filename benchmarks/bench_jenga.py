"""Jenga tower analysis at 640x480: segmentation, the model's instance image, the tower fit.

The model's instance image (``pose.boxes.box_labels``, exact ray-box z-buffer) is timed
against the simulator's rasteriser rendering the same blocks (``sim.render.render``, numpy
backend, no supersampling: the nearest peer that gives an occlusion-correct instance image).
The tower fit is timed per stage on the truth masks of rendered towers. The model-based
tracker (and ``cv2.rapid`` as its peer) is not built yet.
"""

from __future__ import annotations

import time

import numpy as np

from robopercept.pose import tower as tw
from robopercept.pose.boxes import box_labels, undistort_labels
from robopercept.sim.datasets.jenga import BLOCK, render_jenga
from robopercept.sim.render import Material, Scene, render


def ms(fn, repeat: int = 3) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t) / repeat * 1e3


def main() -> None:
    samples = [render_jenga(5, i) for i in range(3)]
    s = samples[0]
    cTw = s.world_T_camera.inverse()
    T = np.array([(cTw @ b.world_T_block).as_matrix() for b in s.blocks])
    half = np.tile(np.array(BLOCK) / 2, (len(T), 1))
    sc = Scene()
    m = sc.material(Material((200.0, 170.0, 120.0), "plain", 1.0))
    for k, b in enumerate(s.blocks):
        sc.add_cuboid(b.world_T_block, BLOCK, m, sc.instance(f"b{k}"), bottom=False)
    ours = ms(lambda: box_labels(T, half, s.camera.K, s.camera.size))
    peer = ms(lambda: render(sc, s.camera, s.world_T_camera, supersample=1, backend="numpy"))
    print(f"{'stage (640x480)':<44}{'ms':>10}")
    print(f"{'instance image, box_labels (ours)':<44}{ours:>10.1f}")
    print(
        f"{'instance image, sim.render numpy (peer)':<44}{peer:>10.1f}   ratio {peer / ours:.1f}x"
    )
    try:
        from robopercept.detect.factory import make_detector
        from robopercept.types.frame import Frame

        seg = make_detector("jenga-blocks")
        print(
            f"{'segmentation, bundled jenga-blocks (int8)':<44}{ms(lambda: seg(Frame(s.image))):>10.1f}"
        )
    except ImportError as e:  # the [dnn] extra
        print(f"segmentation: skipped ({e})")
    for i, smp in enumerate(samples):
        ideal = undistort_labels(smp.instance, smp.camera)
        valid = undistort_labels(np.ones_like(smp.instance), smp.camera) > 0
        t0 = time.perf_counter()
        tw._fit_silhouette(ideal > 0, valid, smp.camera.K, 0.0383, None)
        t1 = time.perf_counter()
        fit = tw.fit_tower(smp.instance, smp.camera)
        t2 = time.perf_counter()
        print(
            f"tower fit, truth masks, tower {i} ({fit.levels} levels):"
            f" {1e3 * (t2 - t1):8.0f} ms total, silhouette {1e3 * (t1 - t0):6.0f} ms"
        )


if __name__ == "__main__":
    main()
