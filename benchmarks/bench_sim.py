"""Simulator speed, per item: laser scans of 360 beams against 500 wall segments (target
>= 2,000 scans/s), 360 x 160 panoramas of the office (target >= 100 frames/s) and 640 x 480
pinhole renders of the facade with the numpy rasteriser (the >= 20 frames/s target is for the
optional moderngl backend).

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
    from robopercept.geometry import SE3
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
    n = 30
    t = time.perf_counter()
    for _ in range(n):
        cam.render(office, pose, table=table)
    pano = (time.perf_counter() - t) / n
    print(
        f"panorama 360x160 (office): {pano * 1e3:.1f} ms/frame = {1 / pano:.0f} frames/s (target 100)"
    )

    facade = load_scenario("facade")
    scene = scene_from_world(facade)
    pin = default_camera()
    T = SE3(ROBOT_T_OPTICAL, [2.0, 0.0, 2.5])
    render(scene, pin, T, backend="numpy")
    n = 5
    t = time.perf_counter()
    for _ in range(n):
        render(scene, pin, T, backend="numpy")
    rt = (time.perf_counter() - t) / n
    print(
        f"pinhole 640x480 facade, numpy rasteriser (supersample 2): {rt * 1e3:.0f} ms/frame = {1 / rt:.1f} frames/s"
    )
    from robopercept.sim.render import gl_available

    if gl_available():
        render(scene, pin, T, backend="moderngl")
        t = time.perf_counter()
        for _ in range(n):
            render(scene, pin, T, backend="moderngl")
        gl = (time.perf_counter() - t) / n
        print(
            f"pinhole 640x480 facade, moderngl rasteriser + numpy shading: {gl * 1e3:.0f} ms/frame = {1 / gl:.1f} frames/s (target 20)"
        )
    else:
        print("moderngl backend unavailable: pip install 'robopercept[render]' (needs EGL)")


if __name__ == "__main__":
    main()
