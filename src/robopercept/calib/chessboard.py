"""Chessboard camera calibration with per-view diagnostics.

``calibrate_chessboard`` finds the board in each image (classic detector + sub-pixel refinement
with a window sized to the board, falling back to OpenCV's sector-based detector), rejects views
that are unreadable, too small, without a board, too blurry or reprojection outliers -- each with
its reason -- and runs OpenCV's extended calibration to get the intrinsics, their standard
deviations and per-view RMS errors.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.calib.synthetic import board_object_points
from robopercept.camera.fisheye import FisheyeCamera
from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import CalibrationError, InvalidInputError
from robopercept.core.status import Status
from robopercept.core.validate import check_positive
from robopercept.geometry import SE3
from robopercept.io.video import natural_key, read_image

__all__ = [
    "IMAGE_EXTENSIONS",
    "BoardDetection",
    "CalibrationResult",
    "calibrate_chessboard",
    "calibrate_from_points",
    "detect_board",
    "parse_board",
    "resolve_images",
]

IMAGE_EXTENSIONS = (
    ".png",
    ".jpg",
    ".jpeg",
    ".bmp",
    ".tif",
    ".tiff",
    ".pgm",
    ".ppm",
    ".pbm",
    ".webp",
    ".jp2",
)
INTRINSIC_NAMES = PinholeCamera.intrinsic_names
#: camera models :func:`calibrate_chessboard` fits
MODELS = ("pinhole", "fisheye")


def parse_board(board: object) -> tuple[int, int]:
    """``(cols, rows)`` inner corners from a pair or a ``"9x6"`` string; both must be >= 3."""
    if isinstance(board, str):
        parts = board.lower().replace("*", "x").split("x")
        try:
            cols, rows = (int(p) for p in parts)
        except ValueError:
            raise InvalidInputError(
                f"board: expected COLSxROWS inner corners such as '9x6', got {board!r}"
            ) from None
    else:
        try:
            cols, rows = (int(v) for v in board)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            raise InvalidInputError(
                f"board: expected (cols, rows) inner corners, got {board!r}"
            ) from None
    if cols < 3 or rows < 3:
        raise InvalidInputError(f"board: expected at least 3x3 inner corners, got {cols}x{rows}")
    return cols, rows


def resolve_images(inputs: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Expand directories into their image files (sorted); files are kept as given."""
    out: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            # every entry with an image extension, sorted naturally; non-regular files (FIFOs,
            # sockets) are kept so that the loader names them as rejected instead of dropping them
            found = sorted(
                (f for f in p.iterdir() if f.suffix.lower() in IMAGE_EXTENSIONS and not f.is_dir()),
                key=lambda f: natural_key(f.name),
            )
            if not found:
                raise InvalidInputError(
                    f"{p}: directory contains no images (looked for {', '.join(IMAGE_EXTENSIONS)})"
                )
            out.extend(found)
        elif p.exists():
            out.append(p)
        else:
            raise InvalidInputError(f"{p}: no such file or directory")
    if not out:
        raise InvalidInputError("no input images given")
    return out


@dataclass
class BoardDetection:
    """Result of looking for the board in one image."""

    name: str
    size: tuple[int, int] | None
    corners: np.ndarray | None = None
    sharpness_px: float = float("nan")
    method: str = ""
    reason: str = ""

    @property
    def found(self) -> bool:
        return self.corners is not None and not self.reason


def _load_gray(item: Any) -> tuple[np.ndarray | None, str]:
    import cv2

    if isinstance(item, np.ndarray):
        return (item if item.ndim == 2 else cv2.cvtColor(item, cv2.COLOR_BGR2GRAY)), ""
    # io.video.read_image: any file name, FIFOs refused, 16-bit and RGBA to 8-bit BGR/grey,
    # truncated files and decoder errors turned into a reason (reliability D1, D8, D9, D18)
    img, why = read_image(item)
    if img is None:
        return None, why
    return (img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)), ""


def _subpix_window(corners: np.ndarray, board: tuple[int, int]) -> int:
    """Half window for cornerSubPix: 11 px (OpenCV sample), but never more than 0.4 of the smallest corner spacing,
    so the window cannot reach a neighbouring corner on small or steeply tilted boards."""
    cols, rows = board
    g = corners.reshape(rows, cols, 2)
    d = min(
        np.linalg.norm(np.diff(g, axis=0), axis=2).min(),
        np.linalg.norm(np.diff(g, axis=1), axis=2).min(),
    )
    return int(np.clip(np.floor(0.4 * d), 2, 11))


def _square_px(corners: np.ndarray, board: tuple[int, int]) -> float:
    """Median side (px) of the board's squares in the image."""
    cols, rows = board
    g = corners.reshape(rows, cols, 2)
    sides = np.concatenate(
        [
            np.linalg.norm(np.diff(g, axis=0), axis=2).ravel(),
            np.linalg.norm(np.diff(g, axis=1), axis=2).ravel(),
        ]
    )
    return float(np.median(sides))


#: a view is too blurry when the board's edge width exceeds this fraction of its square side:
#: corner localisation degrades with blur relative to the pattern, not in absolute pixels (a
#: fixed 5 px rejected 14 sharp-enough 1280x960 views of 50-60 px squares)
MAX_BLUR_FRACTION = 0.2


def detect_board(
    image: Any,
    board: tuple[int, int],
    name: str = "image",
    max_blur_px: float | None = None,
    max_blur_fraction: float = MAX_BLUR_FRACTION,
) -> BoardDetection:
    """Find the inner corners of a ``board = (cols, rows)`` chessboard in one image (path or array).

    A view whose edge width (``cv2.estimateChessboardSharpness``) exceeds ``max_blur_fraction``
    of the median square side is rejected as too blurry (``max_blur_px``, when given, is an
    absolute limit instead).
    """
    import cv2

    if isinstance(image, np.ndarray) and (
        image.dtype != np.uint8
        or image.ndim not in (2, 3)
        or (image.ndim == 3 and image.shape[2] not in (1, 3, 4))
        or min(image.shape[:2]) < 1
    ):
        return BoardDetection(
            name,
            None,
            reason=f"expected a uint8 (H, W) or (H, W, 1|3|4) image, got {image.dtype} {image.shape}",
        )
    if not isinstance(image, (np.ndarray, str, bytes, os.PathLike)):
        raise InvalidInputError(
            f"{name}: expected an image array or a path, got {type(image).__name__}"
        )
    gray, why = _load_gray(image)
    if gray is None:
        return BoardDetection(name, None, reason=f"not a readable image ({why})")
    h, w = gray.shape
    size = (w, h)
    cols, rows = board
    if min(w, h) < 4 * (min(cols, rows) + 1) or max(w, h) < 4 * (max(cols, rows) + 1):
        return BoardDetection(
            name, size, reason=f"image is {w}x{h} px, too small for a {cols}x{rows} board"
        )
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    ok, corners = cv2.findChessboardCorners(gray, board, flags=flags)
    method = "classic"
    if ok:
        c = corners.reshape(-1, 2).astype(np.float32)
        win = _subpix_window(c, board)
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)
        corners = cv2.cornerSubPix(gray, c.reshape(-1, 1, 2), (win, win), (-1, -1), crit)
    else:
        ok, corners = cv2.findChessboardCornersSB(
            gray, board, flags=cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY
        )
        method = "sector"
    if not ok:
        return BoardDetection(name, size, reason=f"board {cols}x{rows} not found")
    corners = corners.reshape(-1, 2).astype(np.float64)
    sharp = float(
        cv2.estimateChessboardSharpness(gray, board, corners.astype(np.float32).reshape(-1, 1, 2))[
            0
        ][0]
    )
    det = BoardDetection(name, size, corners, sharp, method)
    if max_blur_px is not None:
        if sharp > max_blur_px:
            det.reason = f"too blurry (edge width {sharp:.1f} px > {max_blur_px:g} px)"
        return det
    sq = _square_px(corners, board)
    if sharp > max_blur_fraction * sq:
        det.reason = (
            f"too blurry (edge width {sharp:.1f} px = {sharp / sq:.2f} of the {sq:.0f} px squares"
            f" > {max_blur_fraction:g})"
        )
    return det


@dataclass
class CalibrationResult:
    """Calibrated camera with diagnostics. ``ok`` is False (with ``reason``) when the calibration ran
    but should not be trusted (high RMS, poorly constrained intrinsics)."""

    camera: PinholeCamera | FisheyeCamera
    rms_px: float
    per_view_rms_px: np.ndarray
    std: dict[str, float]
    used: list[str]
    rejected: list[tuple[str, str]]
    camera_T_board: list[SE3]
    image_points: list[np.ndarray]
    object_points: np.ndarray
    board: tuple[int, int] | None = None
    square: float = 1.0
    detections: list[BoardDetection] = field(default_factory=list)
    ok: bool = True
    reason: str = ""

    @property
    def status(self) -> Status:
        """``ok``, or ``questionable`` when the calibration ran but should not be trusted."""
        return Status.OK if self.ok else Status.QUESTIONABLE

    def residuals(self) -> list[np.ndarray]:
        """Per-view reprojection residuals ``(K, 2)`` px (observed - projected)."""
        out = []
        for T, uv in zip(self.camera_T_board, self.image_points, strict=True):
            proj, _ = self.camera.project(T.act(self.object_points))
            out.append(uv - proj)
        return out

    def coverage(self, grid: tuple[int, int] = (8, 6)) -> float:
        """Fraction of an ``8x6`` grid of image cells that contain at least one used corner."""
        w, h = self.camera.size
        pts = np.concatenate(self.image_points)
        gx = np.clip((pts[:, 0] / w * grid[0]).astype(int), 0, grid[0] - 1)
        gy = np.clip((pts[:, 1] / h * grid[1]).astype(int), 0, grid[1] - 1)
        return len(set(zip(gx.tolist(), gy.tolist(), strict=True))) / (grid[0] * grid[1])

    def metrics(self) -> dict[str, float]:
        """Flat metrics for ``metrics.json``."""
        c = self.camera
        m: dict[str, float] = {
            "rms_px": self.rms_px,
            "fx": c.fx,
            "fy": c.fy,
            "cx": c.cx,
            "cy": c.cy,
        }
        names = c.intrinsic_names
        m.update({k: float(v) for k, v in zip(names[4:], c.intrinsics[4:], strict=True)})
        m.update({f"std_{k}": v for k, v in self.std.items()})
        m["views_used"] = len(self.used)
        m["views_rejected"] = len(self.rejected)
        m["max_view_rms_px"] = float(np.max(self.per_view_rms_px))
        m["coverage"] = self.coverage()
        m["ok"] = int(self.ok)
        return m


def calibrate_from_points(
    object_points: np.ndarray | Sequence[np.ndarray],
    image_points: Sequence[np.ndarray],
    image_size: tuple[int, int],
    names: Sequence[str] | None = None,
    flags: int = 0,
    reject_outliers: bool = True,
    outlier_factor: float = 3.0,
    outlier_min_px: float = 1.0,
    min_views: int = 3,
    max_rms_px: float = 1.0,
    model: str = "pinhole",
    min_good_views: int = 6,
    min_coverage: float = 0.35,
) -> CalibrationResult:
    """Calibrate from corresponding board points ``(K, 3)`` m and image points ``(K, 2)`` px per view.

    ``model``: ``pinhole`` (Brown–Conrady, ``cv2.calibrateCameraExtended``) or ``fisheye``
    (Kannala–Brandt equidistant, ``cv2.fisheye.calibrate``; ``flags`` are then
    ``cv2.fisheye.CALIB_*`` flags added to recompute-extrinsic and fixed skew). With
    ``reject_outliers`` a view whose RMS exceeds ``max(outlier_factor * median,
    outlier_min_px)`` is dropped (once) and the camera re-estimated.
    """
    import cv2

    if model not in MODELS:
        raise InvalidInputError(f"model: expected one of {', '.join(MODELS)}, got {model!r}")

    names = [f"view[{i}]" for i in range(len(image_points))] if names is None else list(names)
    if len(names) != len(image_points):
        raise InvalidInputError(f"names: expected {len(image_points)} names, got {len(names)}")
    obj = np.asarray(object_points, dtype=np.float64)
    if obj.ndim != 2 or obj.shape[1] != 3:
        raise InvalidInputError(f"object_points: expected shape (K, 3), got {obj.shape}")
    imgs = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in image_points]
    w, h = (int(v) for v in image_size)
    for n, p in zip(names, imgs, strict=True):
        if len(p) != len(obj):
            raise InvalidInputError(f"{n}: expected {len(obj)} image points, got {len(p)}")
        if not np.all(np.isfinite(p)):  # reliability D29: say which point
            k = int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])
            raise InvalidInputError(f"{n}: image point {k} is not finite: {p[k].tolist()}")
        out = (p[:, 0] < -0.5) | (p[:, 0] > w - 0.5) | (p[:, 1] < -0.5) | (p[:, 1] > h - 0.5)
        if out.any():  # reliability D17: points of a bigger image than image_size says
            k = int(np.flatnonzero(out)[0])
            raise InvalidInputError(
                f"{n}: image point {k} at {p[k].round(1).tolist()} px is outside the {w}x{h} image_size"
            )
    if len(imgs) < min_views:
        raise CalibrationError(f"need at least {min_views} views, got {len(imgs)}")
    rejected: list[tuple[str, str]] = []
    keep = list(range(len(imgs)))
    for attempt in range(2):
        obj_pts = [obj.astype(np.float32)] * len(keep)
        img_pts = [imgs[i].astype(np.float32).reshape(-1, 1, 2) for i in keep]
        try:
            if model == "pinhole":
                rms, K, dist, rvecs, tvecs, std_int, _, per_view = cv2.calibrateCameraExtended(
                    obj_pts, img_pts, tuple(image_size), None, None, flags=flags
                )
                cam: PinholeCamera | FisheyeCamera = PinholeCamera(K, dist.ravel()[:5], image_size)
            else:
                rms, K, dist, rvecs, tvecs = cv2.fisheye.calibrate(
                    [o.reshape(1, -1, 3).astype(np.float64) for o in obj_pts],
                    [p.reshape(1, -1, 2).astype(np.float64) for p in img_pts],
                    tuple(image_size),
                    None,
                    None,
                    flags=flags
                    | cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC
                    | cv2.fisheye.CALIB_FIX_SKEW,
                    criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12),
                )
                K[0, 1] = 0.0
                cam = FisheyeCamera(K, dist.ravel()[:4], image_size)
                poses = [SE3.from_rt(r, t) for r, t in zip(rvecs, tvecs, strict=True)]
                per_view = np.array(
                    [
                        np.sqrt(np.mean(np.sum((imgs[i] - cam.project(T.act(obj))[0]) ** 2, 1)))
                        for i, T in zip(keep, poses, strict=True)
                    ]
                )
                rms = float(np.sqrt(np.mean(per_view**2)))
        except cv2.error as exc:
            raise CalibrationError(
                f"OpenCV calibration failed: {str(exc).strip().splitlines()[-1]}"
            ) from None
        except InvalidInputError as exc:  # e.g. a principal point far outside the image
            raise CalibrationError(
                f"calibration diverged ({exc}): add views with more tilt and coverage"
            ) from None
        per_view = per_view.ravel()
        if not reject_outliers or attempt == 1:
            break
        med = float(np.median(per_view))
        limit = max(outlier_factor * med, outlier_min_px)
        bad = [k for k, e in enumerate(per_view) if e > limit]
        if not bad or len(keep) - len(bad) < min_views:
            break
        for k in bad:
            rejected.append(
                (
                    names[keep[k]],
                    f"reprojection outlier ({per_view[k]:.2f} px RMS vs median {med:.2f} px)",
                )
            )
        keep = [i for k, i in enumerate(keep) if k not in bad]
    camera_T_board = [SE3.from_rt(r, t) for r, t in zip(rvecs, tvecs, strict=True)]
    if model == "pinhole":
        std = {k: float(v) for k, v in zip(INTRINSIC_NAMES, std_int.ravel()[:9], strict=True)}
    else:  # cv2.fisheye gives none: from our analytic Jacobians (equal to OpenCV's for pinhole)
        from robopercept.calib.uncertainty import intrinsics_std

        std = intrinsics_std(cam, camera_T_board, obj, [imgs[i] for i in keep])
    result = CalibrationResult(
        camera=cam,
        rms_px=float(rms),
        per_view_rms_px=per_view,
        std=std,
        used=[names[i] for i in keep],
        rejected=rejected,
        camera_T_board=camera_T_board,
        image_points=[imgs[i] for i in keep],
        object_points=obj,
    )
    problems = []
    if rms > max_rms_px:
        problems.append(
            f"RMS reprojection error {rms:.2f} px > {max_rms_px:g} px (check the board size and the corner detections)"
        )
    rel = max(std["fx"] / cam.fx, std["fy"] / cam.fy)
    if not np.isfinite(rel) or rel > 0.02:
        problems.append(
            f"focal length poorly constrained (std {100 * rel:.1f} % of f): add views with more tilt and coverage"
        )
    # the views must constrain the model, not just fit it (a 3-view, 19 %-coverage calibration
    # was reported ok): enough views, corners spread over the image, a pinned principal point
    if len(keep) < min_good_views:
        problems.append(
            f"only {len(keep)} views used (at least {min_good_views} tilted views constrain a lens)"
        )
    cover = result.coverage()
    if cover < min_coverage:
        problems.append(
            f"corners cover only {100 * cover:.0f} % of the image (< {100 * min_coverage:.0f} %): the distortion is extrapolated at the edges"
        )
    w_img, h_img = (int(v) for v in image_size)
    pp = max(std["cx"] / w_img, std["cy"] / h_img)
    if not np.isfinite(pp) or pp > 0.02:
        problems.append(
            f"principal point poorly constrained (std {100 * pp:.1f} % of the image size)"
        )
    if problems:
        result.ok, result.reason = False, "; ".join(problems)
    return result


def common_size(dets: Sequence[BoardDetection], reason: str) -> tuple[int, int] | None:
    """The most common size among views with a board; the others are marked rejected with
    ``reason.format("WxH", "WxH of the rest")``."""
    sizes = [d.size for d in dets if d.found]
    ref = max(set(sizes), key=sizes.count) if sizes else None
    for d in dets:
        if d.found and d.size != ref:
            d.reason = reason.format(f"{d.size[0]}x{d.size[1]}", f"{ref[0]}x{ref[1]}")  # type: ignore[index]
    return ref


def calibrate_chessboard(
    images: Sequence[Any] | str | os.PathLike[str],
    board: tuple[int, int] | str = (9, 6),
    square: float = 1.0,
    names: Sequence[str] | None = None,
    min_views: int = 3,
    max_blur_px: float | None = None,
    flags: int = 0,
    reject_outliers: bool = True,
    progress: Callable[[int, int], None] | None = None,
    workers: int | None = None,
    model: str = "pinhole",
    max_blur_fraction: float = MAX_BLUR_FRACTION,
) -> CalibrationResult:
    """Calibrate a pinhole (default) or ``model="fisheye"`` camera from chessboard views.

    ``images``: a directory, file paths, or uint8 arrays (grey or BGR). ``board``: inner corners
    ``(cols, rows)`` or ``"9x6"``. ``square``: square size in m (sets the unit of the board poses).
    Raises :class:`InvalidInputError` for bad arguments or an empty directory and
    :class:`CalibrationError` when fewer than ``min_views`` views are usable; the message lists
    every image and why it was rejected.
    """
    board = parse_board(board)
    square = check_positive(square, "square")
    if isinstance(images, (str, os.PathLike)):
        images = [images]
    items = list(images)
    if items and not isinstance(items[0], np.ndarray):
        paths = resolve_images(items)
        items = list(paths)
        names = [str(p) for p in paths] if names is None else names
    if not items:
        raise InvalidInputError("images: expected at least one image, got none")
    names = [f"image[{i}]" for i in range(len(items))] if names is None else [str(n) for n in names]
    if len(names) != len(items):
        raise InvalidInputError(f"names: expected {len(items)} names, got {len(names)}")

    dets: list[BoardDetection] = [None] * len(items)  # type: ignore[list-item]
    with ThreadPoolExecutor(max_workers=workers or min(4, os.cpu_count() or 1)) as pool:
        futures = [
            pool.submit(detect_board, it, board, n, max_blur_px, max_blur_fraction)
            for it, n in zip(items, names, strict=True)
        ]
        for i, fut in enumerate(futures):
            dets[i] = fut.result()
            if progress is not None:
                progress(i + 1, len(items))

    ref_size = common_size(dets, "image size {} differs from the other views' {}")
    good = [d for d in dets if d.found]
    rejected = [(d.name, d.reason) for d in dets if not d.found]
    if len(good) < min_views:
        listing = "; ".join(f"{n}: {r}" for n, r in rejected) or "none rejected"
        hint = (
            " (is --board right? it counts inner corners)"
            if any("not found" in r for _, r in rejected)
            else ""
        )
        raise CalibrationError(
            f"only {len(good)} usable view(s) of {len(dets)}, need at least {min_views}{hint}: {listing}"
        )
    result = calibrate_from_points(
        board_object_points(board, square),
        [d.corners for d in good],  # type: ignore[misc]
        ref_size,  # type: ignore[arg-type]
        names=[d.name for d in good],
        flags=flags,
        reject_outliers=reject_outliers,
        min_views=min_views,
        model=model,
    )
    result.rejected = rejected + result.rejected
    result.board, result.square, result.detections = board, square, dets
    return result
