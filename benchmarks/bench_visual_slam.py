"""Visual localization per frame at 640x480: colour-blob detection, tracking and the SLAM
update (EKF-SLAM; FastSLAM 2.0 with 100 particles) on rendered fly-through frames with about
20 posts in view; the issue's target is 33 ms per frame (30 frames/s) in all. The detector is
also timed against bare ``cv2.connectedComponentsWithStats`` on the same saturation mask.
Usage: python benchmarks/bench_visual_slam.py"""

from __future__ import annotations

import time

import cv2
import numpy as np

from robopercept.detect.colorblobs import ColorBlobDetector
from robopercept.pipelines.visual_localization import SIM_CAMERA
from robopercept.sim.flythrough import make_flythrough
from robopercept.slam.sightings import SightingCollector
from robopercept.slam.visual_log import VisualLog
from robopercept.slam.visual_slam import visual_slam


def main() -> None:
    fl = make_flythrough("office", seed=0, length=12.0, rate=10.0, camera=SIM_CAMERA, posts=110)
    frames = [r.image for _, r in fl.frames()]
    det = ColorBlobDetector()
    t0 = time.perf_counter()
    dets = [det(im) for im in frames]
    t_det = (time.perf_counter() - t0) / len(frames)
    t0 = time.perf_counter()
    for im in frames:
        hsv = cv2.cvtColor(im, cv2.COLOR_BGR2HSV)
        mask = ((hsv[..., 1] >= 90) & (hsv[..., 2] >= 50)).astype(np.uint8)
        cv2.connectedComponentsWithStats(mask, connectivity=8)
    t_cc = (time.perf_counter() - t0) / len(frames)
    col = SightingCollector(
        det, fl.camera.size, frame_rate=10.0, class_key="hue_bin", aspect=(6, 9)
    )
    t0 = time.perf_counter()
    for k, im in enumerate(frames):
        col.add(k, im)
    t_all = (time.perf_counter() - t0) / len(frames)
    t_track = t_all - t_det
    a = col.arrays()
    log = VisualLog(
        "bench",
        fl.stamp,
        fl.odometry,
        fl.truth[0],
        a["step"],
        a["track"],
        a["cls"],
        a["uv"],
        fl.camera,
        fl.robot_T_camera,
        box_height=a["box_height"],
        meta={"odometry_alpha": fl.alpha},
    )
    n_det = np.mean([len(d) for d in dets])
    print(
        f"{len(frames)} frames 640x480, {n_det:.1f} blobs and {len(log.step) / log.steps:.1f} kept sightings per frame"
    )
    print(
        f"detect  {1e3 * t_det:7.2f} ms   (bare cv2 mask + connected components {1e3 * t_cc:.2f} ms, ratio {t_det / t_cc:.2f})"
    )
    print(f"track   {1e3 * t_track:7.2f} ms")
    for method, kw in (("ekf-slam", {}), ("fastslam2", {"n_particles": 100})):
        t0 = time.perf_counter()
        visual_slam(log, method=method, sigma_px=3.0, **kw)
        t_slam = (time.perf_counter() - t0) / log.steps
        total = t_all + t_slam
        print(
            f"{method:9s} {1e3 * t_slam:7.2f} ms  -> per frame in all {1e3 * total:.1f} ms "
            f"({'meets' if total <= 0.033 else 'misses'} the 33 ms target)"
        )


if __name__ == "__main__":
    main()
