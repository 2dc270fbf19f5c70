"""Chessboard calibration from a video, a camera or a ROS bag's image topic.

A recording holds hundreds of near-identical views. :func:`calibrate_video` scans at most
``max_frames`` of them (evenly strided when the source knows its length), finds the board in
each (:func:`~robopercept.calib.chessboard.detect_board`, in parallel), and keeps the
``max_views`` most different views: each board view is described by where it sits in the image,
how large it is and how skewed (:func:`board_view_params`, the measures ROS
``camera_calibration`` uses to judge a sample), and views are taken farthest-point first in that
space, so repeated poses are not fed to the solver twice while new ones are.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from itertools import islice
from typing import Any

import numpy as np

from robopercept.calib.chessboard import (
    MAX_BLUR_FRACTION,
    BoardDetection,
    CalibrationResult,
    calibrate_from_points,
    common_size,
    detect_board,
    parse_board,
)
from robopercept.calib.synthetic import board_object_points
from robopercept.core.errors import CalibrationError, InvalidInputError
from robopercept.core.validate import check_positive

__all__ = ["board_view_params", "calibrate_video", "select_views"]


def board_view_params(
    corners: np.ndarray, board: tuple[int, int], size: tuple[int, int]
) -> np.ndarray:
    """Position, size and skew of board views, each in ``[0, 1]``.

    Parameters
    ----------
    corners : (N, K, 2) or (K, 2) array
        Inner corners in px, row-major as :func:`~robopercept.calib.chessboard.detect_board`
        returns them (``K = cols * rows``).
    board : (cols, rows)
        Inner corners of the board.
    size : (width, height)
        Image size in px.

    Returns
    -------
    (N, 4) or (4,) array
        ``x`` and ``y`` (the corners' mean, scaled so that a board touching either image edge is
        0 or 1), ``size`` (sqrt of the outer quadrilateral's area over the image area) and
        ``skew`` (``2 |pi/2 - angle|`` at the top-right corner, capped at 1).
    """
    c = np.asarray(corners, dtype=np.float64)
    one = c.ndim == 2
    c = c[None] if one else c
    cols, rows = board
    if c.ndim != 3 or c.shape[1:] != (cols * rows, 2):
        raise InvalidInputError(
            f"corners: expected (N, {cols * rows}, 2) for a {cols}x{rows} board, got {c.shape}"
        )
    w, h = float(size[0]), float(size[1])
    ul, ur, dr, dl = c[:, 0], c[:, cols - 1], c[:, -1], c[:, -cols]
    # shoelace area of the quadrilateral ul, ur, dr, dl
    quad = np.stack([ul, ur, dr, dl], axis=1)
    x, y = quad[..., 0], quad[..., 1]
    area = 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1))
    border = np.sqrt(area)
    mean = c.mean(axis=1)
    px = np.clip((mean[:, 0] - border / 2) / np.maximum(w - border, 1e-9), 0.0, 1.0)
    py = np.clip((mean[:, 1] - border / 2) / np.maximum(h - border, 1e-9), 0.0, 1.0)
    psize = np.sqrt(area / (w * h))
    a, b = ul - ur, dr - ur
    cosang = np.sum(a * b, axis=1) / np.maximum(
        np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-12
    )
    skew = np.minimum(1.0, 2.0 * np.abs(np.pi / 2 - np.arccos(np.clip(cosang, -1.0, 1.0))))
    out = np.stack([px, py, psize, skew], axis=1)
    return out[0] if one else out


def select_views(params: np.ndarray, max_views: int, min_distance: float = 0.02) -> np.ndarray:
    """Indices of at most ``max_views`` mutually different views, farthest-point first.

    Parameters
    ----------
    params : (N, D) array
        One row per view (e.g. :func:`board_view_params`).
    max_views : int
        Most views to keep.
    min_distance : float
        A view closer than this (L1 distance of ``params``) to every kept view adds nothing and
        ends the selection.

    Returns
    -------
    (M,) int array
        Row indices in the order they were chosen; row 0 first (when ``N > 0``).
    """
    p = np.asarray(params, dtype=np.float64)
    if p.ndim != 2:
        raise InvalidInputError(f"params: expected an (N, D) array, got shape {p.shape}")
    if max_views < 1:
        raise InvalidInputError(f"max_views: expected >= 1, got {max_views}")
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    chosen = [0]
    dist = np.abs(p - p[0]).sum(axis=1)
    while len(chosen) < min(max_views, len(p)):
        k = int(np.argmax(dist))
        if dist[k] < min_distance:
            break
        chosen.append(k)
        dist = np.minimum(dist, np.abs(p - p[k]).sum(axis=1))
    return np.asarray(chosen, dtype=np.int64)


def _gray(img: np.ndarray) -> np.ndarray:
    import cv2

    if img.ndim == 2:
        return img
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def _strided(source: Any, max_frames: int) -> tuple[Iterator[Any], int, int]:
    """The frames to scan, how many that is expected to be, and the stride."""
    n = int(getattr(source, "n_frames", 0) or 0)
    every = max(1, -(-n // max_frames)) if n else 1
    expected = -(-n // every) if n else max_frames
    return islice(iter(source), 0, None, every), min(expected, max_frames), every


def calibrate_video(
    source: Any,
    board: tuple[int, int] | str = (9, 6),
    square: float = 1.0,
    *,
    max_frames: int = 600,
    max_views: int = 40,
    min_views: int = 3,
    model: str = "pinhole",
    flags: int = 0,
    reject_outliers: bool = True,
    max_blur_fraction: float = MAX_BLUR_FRACTION,
    progress: Callable[[int, int], None] | None = None,
    workers: int | None = None,
) -> tuple[CalibrationResult, np.ndarray | None]:
    """Calibrate a camera from the chessboard views of an image stream.

    Parameters
    ----------
    source : ImageSource or path
        Anything :func:`~robopercept.io.video.open_source` opens (a video file, a camera
        index, a ROS bag with one image topic) or an open ``ImageSource``.
    board, square
        Inner corners ``(cols, rows)`` or ``"9x6"``; square side in m.
    max_frames : int
        Most frames scanned for the board (evenly strided over a source of known length, the
        first ``max_frames`` otherwise).
    max_views : int
        Most views given to the solver (:func:`select_views` over :func:`board_view_params`).
    min_views, model, flags, reject_outliers, max_blur_fraction
        As :func:`~robopercept.calib.chessboard.calibrate_chessboard`.
    progress : callable, optional
        ``progress(frames_scanned, frames_expected)``.
    workers : int, optional
        Detection threads (default ``min(4, cpu_count)``).

    Returns
    -------
    result : CalibrationResult
        ``rejected`` names each scanned frame without a usable board; frames with a board that
        were not selected are neither used nor rejected (``detections`` holds every scanned
        frame's detection).
    preview : (H, W) uint8 array or None
        The first frame with a board (grey), for figures.

    Raises
    ------
    CalibrationError
        Fewer than ``min_views`` frames show the board.
    """
    from robopercept.io.video import open_source

    board = parse_board(board)
    square = check_positive(square, "square")
    if int(max_frames) < 1:
        raise InvalidInputError(f"max_frames: expected >= 1, got {max_frames}")
    if int(max_views) < min_views:
        raise InvalidInputError(f"max_views: expected >= min_views ({min_views}), got {max_views}")
    src = open_source(source)
    frames, expected, _ = _strided(src, int(max_frames))
    workers = workers or min(4, os.cpu_count() or 1)
    dets: list[BoardDetection] = []
    preview: np.ndarray | None = None
    with ThreadPoolExecutor(max_workers=workers) as pool:
        while len(dets) < max_frames:
            chunk = list(islice(frames, min(4 * workers, int(max_frames) - len(dets))))
            if not chunk:
                break
            grays = [_gray(fr.image) for fr in chunk]
            found = pool.map(
                lambda g, name: detect_board(g, board, name, max_blur_fraction=max_blur_fraction),
                grays,
                [str(fr.frame_id) for fr in chunk],
            )
            for g, d in zip(grays, found, strict=True):
                dets.append(d)
                if preview is None and d.found:
                    preview = g
            if progress is not None:
                progress(len(dets), max(expected, len(dets)))
    bad = [(n, f"unreadable frame ({r})") for n, r in src.bad]
    if not dets and not bad:
        raise InvalidInputError(f"{src.name}: no frames")
    ref_size = common_size(dets, "frame size {} differs from the stream's {}")
    good = [d for d in dets if d.found]
    rejected = bad + [(d.name, d.reason) for d in dets if not d.found]
    if len(good) < min_views:
        raise CalibrationError(
            f"{src.name}: the {board[0]}x{board[1]} board was found in {len(good)} of "
            f"{len(dets)} scanned frame(s), need at least {min_views} (is --board right? it "
            "counts inner corners)"
        )
    corners = np.stack([d.corners for d in good])  # type: ignore[misc]
    keep = select_views(board_view_params(corners, board, ref_size), int(max_views))  # type: ignore[arg-type]
    result = calibrate_from_points(
        board_object_points(board, square),
        [corners[k] for k in keep],
        ref_size,  # type: ignore[arg-type]
        names=[good[k].name for k in keep],
        flags=flags,
        reject_outliers=reject_outliers,
        min_views=min_views,
        model=model,
    )
    result.rejected = rejected + result.rejected
    result.board, result.square, result.detections = board, square, dets
    return result, preview
