"""Project and undistort 10^6 points: robopercept vs OpenCV, same process, printed as ratios.

OpenCV's ``undistortPoints`` stops after 5 fixed-point iterations by default, which leaves errors
of several 1e-3 px on a strongly distorted lens; it is timed both that way and with the
criteria needed to match our 1e-12 accuracy.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from robopercept.camera import PinholeCamera

N = 1_000_000
REPEAT = 5


def best_of(fn, repeat: int = REPEAT) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    cam = PinholeCamera(
        [[536.07, 0, 342.37], [0, 536.02, 235.54], [0, 0, 1]],
        [-0.2651, -0.0467, 0.0018, -0.0003, 0.2523],
        (640, 480),
    )
    rng = np.random.default_rng(0)
    uv = np.stack([rng.uniform(0, 639, N), rng.uniform(0, 479, N)], 1)
    pts = cam.unproject(uv, rng.uniform(0.5, 10.0, N))
    K, d = cam.K, cam.dist
    zero = np.zeros(3)
    exact = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-15)

    rows = []
    t_ours = best_of(lambda: cam.project(pts))
    t_cv = best_of(lambda: cv2.projectPoints(pts, zero, zero, K, d))
    rows.append(("project 1e6 points", t_ours, t_cv, "cv2.projectPoints"))

    uvc = uv.reshape(-1, 1, 2)
    t_ours = best_of(lambda: cam.undistort_points(uv))
    t_cv5 = best_of(lambda: cv2.undistortPoints(uvc, K, d, P=K))
    t_cvx = best_of(lambda: cv2.undistortPoints(uvc, K, d, R=None, P=K, criteria=exact))
    rows.append(
        ("undistort 1e6 points", t_ours, t_cv5, "cv2.undistortPoints (default 5 iterations)")
    )
    rows.append(("undistort 1e6 points", t_ours, t_cvx, "cv2.undistortPoints (converged, 1e-15)"))

    ours_u, _ = cam.undistort_points(uv)
    ref5 = cv2.undistortPoints(uvc, K, d, P=K).reshape(-1, 2)
    refx = cv2.undistortPoints(uvc, K, d, R=None, P=K, criteria=exact).reshape(-1, 2)
    print(f"{'task':<24}{'ours [s]':>10}{'peer [s]':>10}{'ours/peer':>11}  peer")
    for task, a, b, peer in rows:
        print(f"{task:<24}{a:>10.4f}{b:>10.4f}{a / b:>11.2f}  {peer}")
    print(
        f"max |ours - cv2 default| = {np.abs(ours_u - ref5).max():.2e} px; |ours - cv2 converged| = {np.abs(ours_u - refx).max():.2e} px"
    )
    back, _ = cam.project(np.concatenate([cam.normalize(uv), np.ones((N, 1))], 1))
    print(f"round trip |project(undistort(uv)) - uv| max = {np.abs(back - uv).max():.2e} px")


if __name__ == "__main__":
    main()
