"""Jenga tower analysis at 640x480: segmentation, the model's instance image, the tower fit.

The model's instance image (``pose.boxes.box_labels``, exact ray-box z-buffer) is timed
against the simulator's rasteriser rendering the same blocks (``sim.render.render``, numpy
backend, no supersampling: the nearest peer that gives an occlusion-correct instance image).
The tower fit is timed per stage on the truth masks of rendered towers. The model-based
tracker (``pose.tracking.ModelTracker``) runs on rendered approach sequences from the same
perturbed start as its peer ``cv2.rapid.Rapid`` (OpenCV contrib's RAPID: silhouette search
lines on the same blocks as a triangle mesh, 3 iterations a frame); both are scored by
``eval.tracking`` against the truth. The renders are made first and not timed.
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


def _mesh(model):
    """The model's faces as triangles (fans), for ``cv2.rapid``."""
    pts = model.points.astype(np.float32)
    tris = []
    for f in model.point_faces:
        idx = list(f.indices)
        tris += [[idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1)]
    return pts, np.array(tris, np.int32)


def rapid_track(seq, images, T0):
    """``cv2.rapid`` over the sequence from ``T0``: per-frame poses and seconds."""
    import cv2

    from robopercept.geometry import SE3

    pts, tris = _mesh(seq.model())
    trk = cv2.rapid.Rapid_create(pts, tris)
    cam = seq.camera
    maps = None
    if cam.has_distortion:
        maps = cv2.initUndistortRectifyMap(cam.K, cam.dist, None, cam.K, cam.size, cv2.CV_16SC2)
    rvec, tvec = (v.reshape(3, 1).astype(np.float64) for v in T0.as_rt())
    poses, secs = [], []
    for img in images:
        g = img if maps is None else cv2.remap(img, maps[0], maps[1], cv2.INTER_LINEAR)
        t = time.perf_counter()
        try:
            for _ in range(3):
                _, rvec, tvec = trk.compute(g, 40, 20, cam.K, rvec, tvec)
        except cv2.error:
            pass  # keeps the last pose (RAPID's OLS/GOS variants abort outright)
        secs.append(time.perf_counter() - t)
        poses.append(SE3.from_rt(rvec.ravel(), tvec.ravel()))
    return poses, np.array(secs)


def tracking(n: int = 5, frames: int = 30) -> None:
    from robopercept.eval.tracking import score_tracking
    from robopercept.sim.datasets.jenga_approach import approach_sequence
    from robopercept.sim.jenga_loop import perturb, track_approach

    print(f"\ntracking {n} rendered approach sequences x {frames} frames (640x480)")
    print(f"{'tracker':<34}{'ms/frame':>10}{'p90 ms':>9}{'mm':>8}{'deg':>8}{'lost':>6}")
    rows = {"ModelTracker (ours)": [], "cv2.rapid (peer)": []}
    for s in range(n):
        seq = approach_sequence(100 + s, frames=frames)
        images = [seq.image(k) for k in range(len(seq))]
        ours = track_approach(seq, seed=s, images=images)
        rows["ModelTracker (ours)"].append((ours.score, ours.seconds[1:]))
        T0 = perturb(seq.camera_T_target(0), np.random.default_rng(s), 0.002, 1.0)
        poses, secs = rapid_track(seq, images, T0)
        truth = [seq.camera_T_target(k) for k in range(len(seq))]
        rows["cv2.rapid (peer)"].append((score_tracking(poses, truth), secs[1:]))
    # re-initialisation: ORB matching on the keyframes learnt so far, PnP RANSAC, one edge step
    seq = approach_sequence(100, frames=frames)
    from robopercept.sim.jenga_loop import _tracker

    trk = _tracker(seq, 3, None)
    trk.init(seq.image(0), seq.camera_T_target(0))
    for k in range(1, 16):
        trk.track(seq.image(k))
    img = seq.image(20)
    reinit = ms(lambda: trk.reinitialise(img), repeat=5)
    for name, runs in rows.items():
        sec = np.concatenate([r[1] for r in runs]) * 1e3
        em = np.concatenate([r[0].err_m for r in runs]) * 1e3
        er = np.rad2deg(np.concatenate([r[0].err_rad for r in runs]))
        lost = sum(r[0].lost_frames for r in runs)
        print(
            f"{name:<34}{np.median(sec):>10.1f}{np.percentile(sec, 90):>9.1f}"
            f"{np.nanmedian(em):>8.2f}{np.nanmedian(er):>8.2f}{lost:>6}"
        )
    print(f"{'re-initialisation (ORB + PnP RANSAC + edges)':<44}{reinit:>10.1f} ms")


if __name__ == "__main__":
    main()
    tracking()
