"""Calibration pipeline: chessboard images (or rendered boards) -> camera.yaml, metrics, plots, report."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robopercept.calib import (
    CalibrationResult,
    calibrate_chessboard,
    parse_board,
    render_board_views,
    resolve_images,
)
from robopercept.calib.chessboard import IMAGE_EXTENSIONS
from robopercept.calib.synthetic import SyntheticBoardViews
from robopercept.calib.video import calibrate_video
from robopercept.camera import save_camera
from robopercept.io.rosbag import is_bag
from robopercept.io.video import ImageSource, open_source, read_image
from robopercept.pipelines._common import (
    PipelineRun,
    Progress,
    run_meta,
    stage_progress,
    staged,
    write_metrics,
)
from robopercept.viz import Report, new_figure, printable, save_figure

__all__ = ["run_calibration"]

#: rejected views listed in the report (a recording can reject hundreds of frames; all of them
#: are in metrics.json)
MAX_REJECTED_ROWS = 50


def _truth_metrics(res: CalibrationResult, truth: SyntheticBoardViews) -> dict[str, float]:
    c, t = res.camera, truth.camera
    m = {
        "fx_err_pct": 100.0 * abs(c.fx - t.fx) / t.fx,
        "fy_err_pct": 100.0 * abs(c.fy - t.fy) / t.fy,
        "cx_err_px": abs(c.cx - t.cx),
        "cy_err_px": abs(c.cy - t.cy),
    }
    errs = [
        np.linalg.norm(d.corners - tc, axis=1)
        for d, tc in zip(res.detections, truth.corners, strict=True)
        if d.found
    ]
    if errs:
        e = np.concatenate(errs)
        m["corner_err_rms_px"] = float(np.sqrt(np.mean(e * e)))
    # reprojection of a dense grid through both models: how far apart the two lenses are
    w, h = t.size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, 33), np.linspace(0, h - 1, 25))
    rays = t.unproject(np.stack([uu.ravel(), vv.ravel()], 1), 1.0)
    a, _ = t.project(rays)
    b, _ = c.project(rays)
    m["model_err_max_px"] = float(np.max(np.linalg.norm(a - b, axis=1)))
    return m


def _residual_figure(res: CalibrationResult) -> bytes:
    fig, (ax1, ax2) = new_figure(1, 2, size=(10.5, 4.0))
    names = [printable(Path(n).name) for n in res.used]
    ax1.bar(range(len(names)), res.per_view_rms_px, color="#4477aa")
    ax1.axhline(res.rms_px, color="k", ls="--", lw=1, label=f"overall RMS {res.rms_px:.3f} px")
    ax1.set_xticks(range(len(names)), names, rotation=70, fontsize=7)
    ax1.set_ylabel("RMS reprojection error [px]")
    ax1.set_title("Per-view error")
    ax1.legend()
    r = np.concatenate(res.residuals())
    ax2.scatter(r[:, 0], r[:, 1], s=3, alpha=0.5, color="#cc6677")
    lim = max(0.5, float(np.abs(r).max()) * 1.1)
    ax2.set_xlim(-lim, lim)
    ax2.set_ylim(-lim, lim)
    ax2.set_aspect("equal")
    ax2.axhline(0, color="k", lw=0.5)
    ax2.axvline(0, color="k", lw=0.5)
    ax2.set_xlabel("residual u [px]")
    ax2.set_ylabel("residual v [px]")
    ax2.set_title("Corner residuals (all views)")
    return save_figure(fig)


def _coverage_figure(res: CalibrationResult) -> bytes:
    fig, ax = new_figure(size=(6.4, 5.0))
    w, h = res.camera.size
    for uv in res.image_points:
        ax.plot(uv[:, 0], uv[:, 1], ".", ms=2)
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_aspect("equal")
    ax.set_title(f"Corner coverage ({100 * res.coverage():.0f} % of 8x6 cells)")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    return save_figure(fig)


def _undistort_figure(res: CalibrationResult, image: np.ndarray) -> bytes:
    import cv2

    und = res.camera.undistort_image(image)
    fig, (a, b) = new_figure(1, 2, size=(10.5, 4.0))
    for ax, im, title in ((a, image, "input"), (b, und, "undistorted")):
        ax.imshow(
            im if im.ndim == 2 else cv2.cvtColor(im, cv2.COLOR_BGR2RGB),
            cmap="gray",
            vmin=0,
            vmax=255,
        )
        ax.set_title(title)
        ax.axis("off")
    return save_figure(fig)


def _default_camera(model: str):
    from robopercept.calib.synthetic import default_camera
    from robopercept.camera import FisheyeCamera

    if model == "fisheye":
        K = [[300.0, 0.0, 322.0], [0.0, 300.6, 237.5], [0.0, 0.0, 1.0]]
        return FisheyeCamera(K, [0.02, -0.01, 0.003, -0.0005], (640, 480), name="synthetic_fisheye")
    return default_camera()


def _stream(source: object) -> bool:
    """True when ``source`` is an image stream (an ImageSource, a video file, a ROS bag)."""
    if isinstance(source, ImageSource):
        return True
    if not isinstance(source, (str, os.PathLike)):
        return False
    p = Path(source)
    return is_bag(p) or (p.is_file() and p.suffix.lower() not in IMAGE_EXTENSIONS)


@staged()
def run_calibration(
    source: Sequence[str | Path] | str | Path | ImageSource | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    board: tuple[int, int] | str = (9, 6),
    square: float = 0.025,
    n_views: int = 20,
    model: str = "pinhole",
    max_frames: int = 600,
    max_views: int = 40,
) -> PipelineRun[CalibrationResult]:
    """Calibrate a camera and write ``camera.yaml``, ``metrics.json``, plots and ``report.html``.

    Parameters
    ----------
    source : image files / folders, a video, a ROS bag or an ImageSource, or None
        Chessboard photos (each is a view); or a recording, of which at most ``max_frames``
        frames are scanned and the ``max_views`` most different board views used
        (:func:`~robopercept.calib.video.calibrate_video`); None renders ``n_views`` boards
        with known truth (``run.truth``).
    out : path
        Run directory.
    seed : int
        Seed of the rendered default views.
    progress : callable, optional
        ``progress(stage, done, total)``.
    board : (cols, rows) or "COLSxROWS"
        Inner corners of the board.
    square : float
        Square size in m.
    n_views : int
        Rendered views when ``source`` is None.
    model : str
        ``pinhole`` (Brown–Conrady) or ``fisheye`` (Kannala–Brandt); the rendered default for
        ``fisheye`` is a 640x480 fisheye lens with known truth.
    max_frames, max_views : int
        Frames scanned and views used when ``source`` is a recording.
    """

    out = Path(out)
    if isinstance(source, (list, tuple)) and len(source) == 1 and _stream(source[0]):
        source = source[0]
    inputs = [source] if isinstance(source, (str, Path)) else source
    on_board = stage_progress(progress, "detecting boards")
    board = parse_board(board)
    truth = None
    scanned: int | None = None
    if _stream(source):
        src = open_source(source)  # type: ignore[arg-type]
        res, first = calibrate_video(
            src,
            board,
            square,
            max_frames=max_frames,
            max_views=max_views,
            model=model,
            progress=on_board,
        )
        scanned = len(res.detections)
        source = f"{src.name}: {scanned} frame(s) scanned"
        first_name = next(d.name for d in res.detections if d.found)
    elif inputs:
        paths = resolve_images(inputs)
        res = calibrate_chessboard(
            [str(p) for p in paths], board, square, progress=on_board, model=model
        )
        first_name = res.used[0]
        first = read_image(first_name)[0]
        source = [str(p) for p in paths]
    else:
        truth = render_board_views(
            n_views, camera=_default_camera(model), board=board, square=square, seed=seed
        )
        res = calibrate_chessboard(
            truth.images, board, square, names=truth.names, progress=on_board, model=model
        )
        first_name = res.used[0]
        first = truth.images[truth.names.index(first_name)]
        source = f"rendered: {n_views} synthetic views, seed {seed}"

    metrics = res.metrics()
    if truth is not None:
        metrics.update(_truth_metrics(res, truth))
    meta = run_meta(
        "calibrate",
        inputs=source,
        board=f"{board[0]}x{board[1]}",
        square_m=square,
        model=model,
        seed=seed,
        ok=res.ok,
        reason=res.reason,
        views_used=res.used,
        views_rejected=[{"image": n, "reason": r} for n, r in res.rejected],
        frames_scanned=scanned,
    )
    files = {
        "camera": save_camera(res.camera, out / "camera.yaml"),
        "metrics": write_metrics(out / "metrics.json", metrics, meta),
    }
    figs = {
        "reprojection_errors.png": (_residual_figure(res), "Per-view RMS and corner residuals"),
        "coverage.png": (_coverage_figure(res), "Where the used corners fall in the image"),
        "undistorted.png": (
            _undistort_figure(res, first),
            f"{printable(Path(first_name).name)} before and after undistortion",
        ),
    }
    from robopercept.core.atomic import atomic_write_bytes

    for name, (png, _) in figs.items():
        files[name] = atomic_write_bytes(out / name, png)

    report = Report(
        "robopercept calibrate",
        meta={
            "board": meta["board"],
            "square": f"{square} m",
            "version": meta["robopercept_version"],
        },
    )
    s = report.section("Camera calibration")
    s.status(res.ok, "Calibration OK" if res.ok else f"Calibration questionable: {res.reason}")
    s.text(
        f"Input: {source if isinstance(source, str) else f'{len(source)} image(s)'}. "
        f"{len(res.used)} view(s) used, {len(res.rejected)} rejected."
    )
    names = res.camera.intrinsic_names
    intr = [[k, float(v), res.std[k]] for k, v in zip(names, res.camera.intrinsics, strict=True)]
    if truth is not None and truth.camera.intrinsic_names == names:
        intr = [[*row, float(t)] for row, t in zip(intr, truth.camera.intrinsics, strict=True)]
        s.table(intr, ["parameter", "estimate", "std (OpenCV)", "truth"])
    else:
        s.table(intr, ["parameter", "estimate", "std (OpenCV)"])
    s.table({k: v for k, v in metrics.items() if not k.startswith("std_") and k not in names})
    if res.rejected:
        rows = [[Path(n).name, r] for n, r in res.rejected[:MAX_REJECTED_ROWS]]
        if len(res.rejected) > MAX_REJECTED_ROWS:
            rows.append([f"... {len(res.rejected) - MAX_REJECTED_ROWS} more", "see metrics.json"])
        s.table(rows, ["rejected image", "reason"])
    for png, cap in figs.values():
        s.figure(png, cap)
    files["report"] = report.write(out / "report.html")
    return PipelineRun(out, metrics, files["report"], files, res, report, res.status, truth, meta)
