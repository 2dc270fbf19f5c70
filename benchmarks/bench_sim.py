"""Simulator speed, per item: laser scans of 360 beams against 500 wall segments (target
>= 2,000 scans/s), 360 x 160 panoramas of the office (target >= 100 frames/s), 640 x 480
pinhole renders of the facade and the office with the numpy renderer (the oracle) and the
moderngl backend side by side (target >= 20 frames/s at supersample 2), and Jenga dataset
images per minute (target >= 300).

Peer for the laser: the straightforward per-beam loop over a segment array (what course scripts
do), timed on fewer scans.
"""

from __future__ import annotations

import time

import numpy as np

from robopercept.sim import cast_rays


def per_beam_loop(o: np.ndarray, angles: np.ndarray, seg: np.ndarray) -> np.ndarray:
    out = np.full(len(angles), np.nan)
    p = seg[:, :2] - o
    e = seg[:, 2:] - seg[:, :2]
    for i, a in enumerate(angles):
        d = np.array([np.cos(a), np.sin(a)])
        den = d[0] * e[:, 1] - d[1] * e[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (p[:, 0] * e[:, 1] - p[:, 1] * e[:, 0]) / den
            u = (p[:, 0] * d[1] - p[:, 1] * d[0]) / den
        ok = (den != 0) & (t > 0) & (u >= 0) & (u <= 1)
        if ok.any():
            out[i] = t[ok].min()
    return out


def main() -> None:
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 20, (500, 2))
    seg = np.concatenate([a, a + rng.normal(0, 1.0, (500, 2))], axis=1)
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    o = np.array([10.0, 10.0])
    cast_rays(o, angles, seg)
    n = 200
    t = time.perf_counter()
    for _ in range(n):
        r, _ = cast_rays(o, angles, seg, 30.0)
    ours = (time.perf_counter() - t) / n
    m = 10
    t = time.perf_counter()
    for _ in range(m):
        ref = per_beam_loop(o, angles, seg)
    loop = (time.perf_counter() - t) / m
    ref[ref > 30] = np.nan
    assert np.allclose(np.nan_to_num(r, nan=-1), np.nan_to_num(ref, nan=-1), atol=1e-9)
    print(f"{'task':<34}{'ours [ms]':>10}{'peer [ms]':>10}{'ours/peer':>11}  peer")
    print(
        f"{'laser 360 beams x 500 segments':<34}{ours * 1e3:>10.3f}{loop * 1e3:>10.3f}{ours / loop:>11.3f}  per-beam numpy loop"
    )
    print(f"scans/s: {1 / ours:.0f} (target 2000)")

    from robopercept.calib import default_camera
    from robopercept.geometry import SE3, SO3
    from robopercept.sim.panorama import PanoramicCamera
    from robopercept.sim.render import render, scene_from_world
    from robopercept.sim.run import ROBOT_T_OPTICAL
    from robopercept.sim.scene2d import ObstacleTable
    from robopercept.sim.world import load_scenario

    office = load_scenario("office")
    cam = PanoramicCamera()
    table = ObstacleTable.from_world(office)
    pose = np.array([9.5, 9.8, 0.5])
    cam.render(office, pose, table=table)
    pin = default_camera()
    n = 30
    t = time.perf_counter()
    for _ in range(n):
        cam.render(office, pose, table=table)
    pano = (time.perf_counter() - t) / n
    print(
        f"panorama 360x160 (office): {pano * 1e3:.1f} ms/frame = {1 / pano:.0f} frames/s (target 100)"
    )

    from robopercept.sim.render import gl_available

    gl = gl_available()
    print(
        f"{'pinhole 640x480 render':<34}{'numpy [ms]':>11}{'GL [ms]':>9}{'GL fps':>8}{'numpy/GL':>10}"
    )
    for name, pos, yaw in (("facade", [2.5, -1.0, 2.2], 0.2), ("office", [9.5, 9.8, 1.2], 0.4)):
        scene = scene_from_world(load_scenario(name))
        T = SE3(SO3.from_rpy(0.03, -0.05, yaw) @ ROBOT_T_OPTICAL, pos)
        for s in (1, 2):
            row = {}
            for backend, n in (("numpy", 3), ("moderngl", 20)):
                if backend == "moderngl" and not gl:
                    continue
                render(scene, pin, T, supersample=s, backend=backend)
                ts = []
                for _ in range(n):
                    t = time.perf_counter()
                    render(scene, pin, T, supersample=s, backend=backend)
                    ts.append(time.perf_counter() - t)
                row[backend] = float(np.median(ts))
            label = f"{name}, supersample {s}"
            if gl:
                g = row["moderngl"]
                print(
                    f"{label:<34}{row['numpy'] * 1e3:>11.0f}{g * 1e3:>9.1f}{1 / g:>8.1f}{row['numpy'] / g:>10.1f}"
                )
            else:
                print(f"{label:<34}{row['numpy'] * 1e3:>11.0f}")
    print("target: >= 20 frames/s with the moderngl backend (supersample 2)")
    if not gl:
        print("moderngl backend unavailable: pip install 'robopercept[render]' (needs EGL)")
        return
    from robopercept.sim.datasets.jenga import render_jenga

    render_jenga(0, 0)
    n = 20
    t = time.perf_counter()
    for i in range(n):
        render_jenga(0, i)
    dt = (time.perf_counter() - t) / n
    print(
        f"Jenga dataset images (640x480, supersample 2, one process): {60 / dt:.0f} images/min (target 300)"
    )


if __name__ == "__main__":
    main()
