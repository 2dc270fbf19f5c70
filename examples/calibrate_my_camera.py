"""Calibrate a camera from chessboard photos and save a ROS camera.yaml.

    python examples/calibrate_my_camera.py photos/ --board 9x6 --square 0.025 --out camera.yaml

Without photos it renders 12 boards with a known camera and prints how close the estimate is.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2

from robopercept.calib import calibrate_chessboard, render_board_views
from robopercept.calib.chessboard import parse_board, resolve_images
from robopercept.camera import save_camera


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("images", nargs="*", help="chessboard photos or folders of them")
    ap.add_argument("--board", default="9x6", help="inner corners COLSxROWS")
    ap.add_argument("--square", type=float, default=0.025, help="square size in m")
    ap.add_argument("--out", default="camera.yaml")
    args = ap.parse_args()
    board = parse_board(args.board)
    truth = None
    images = args.images
    if not images:  # rendered boards, written as files like a user's photos
        views = render_board_views(12, board=board, square=args.square, seed=0)
        truth, tmp = views.camera, Path(tempfile.mkdtemp())
        for name, img in zip(views.names, views.images, strict=True):
            cv2.imwrite(str(tmp / f"{name}.png"), img)
        images = [str(tmp)]
    res = calibrate_chessboard([str(p) for p in resolve_images(images)], board, args.square)
    cam = res.camera
    print(f"RMS {res.rms_px:.3f} px from {len(res.used)} views ({len(res.rejected)} rejected)")
    print(
        f"fx {cam.fx:.2f}  fy {cam.fy:.2f}  cx {cam.cx:.2f}  cy {cam.cy:.2f}  dist {cam.dist.round(4).tolist()}"
    )
    if truth is not None:
        print(
            f"truth fx {truth.fx:.2f} fy {truth.fy:.2f}: error {abs(cam.fx - truth.fx):.2f} / {abs(cam.fy - truth.fy):.2f} px"
        )
    if not res.ok:
        print(f"warning: {res.reason}")
    print(f"saved {save_camera(cam, args.out)}")


if __name__ == "__main__":
    main()
