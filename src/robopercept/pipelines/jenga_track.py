"""Tracking a Jenga block through a video: ``robopercept jenga --track [VIDEO|DIR]``.

The tower is fitted on the first frame where the fit succeeds (up to 10 are tried; the
frames before are listed as skipped) (:func:`robopercept.pose.tower.fit_tower` on the
segmenter's masks), the target block and every block within three levels of it become the
tracked ``.cao`` model (the next two levels hide parts of it), and
:class:`robopercept.pose.tracking.ModelTracker` follows it through the remaining frames,
re-initialising by ORB when it is lost. The default source is a rendered approach of the
eye-in-hand camera to a pre-push pose (``approach_sequence(seed)``), scored against its truth;
there the first frame's fit uses the rendered instance image (a perfect segmenter: the
segmenter's own accuracy is ``robopercept jenga``'s business).

Outputs: ``tower.json`` (the first frame's fit), ``tower.cao`` (the tracked model, target
frame), ``trajectory.tum`` (the camera in the tower frame per tracked frame), ``tracking.csv``
(per frame: status, quality, edges, points, ms; errors when the truth is known), ``frames/``
(the tracked model drawn on every frame), ``metrics.json`` and ``report.html``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.atomic import atomic_write_bytes, atomic_write_json, atomic_write_text
from robopercept.core.errors import InvalidInputError, RoboperceptError
from robopercept.core.status import Status
from robopercept.eval.tracking import score_tracking
from robopercept.geometry import SE3, SO3
from robopercept.io.video import ImageSource
from robopercept.pipelines._common import PipelineRun, Progress, run_meta, staged, write_metrics
from robopercept.pipelines.jenga import labels_from_masks, tower_record
from robopercept.pose.jenga import context_model, default_target, section_model
from robopercept.pose.tower import TowerFit, fit_tower
from robopercept.pose.tracking import ModelTracker, TrackResult
from robopercept.types.frame import Frame
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["JengaTrack", "run_jenga_track"]

Key = tuple[int, int]
_MAX_INIT_TRIES = 10  # frames tried for the first tower fit before giving up
_FLIP = SE3(SO3.exp([0.0, 0.0, np.pi]), np.zeros(3))  # a block's 180-degree twin


@dataclass
class JengaTrack:
    """The first frame's fit, the target ``(level 0-based, slot)`` and every frame's result."""

    fit: TowerFit
    target: Key
    results: list[TrackResult]
    tower_T_target: SE3


def _blocks(fit: TowerFit) -> dict[Key, SE3]:
    """Blocks the tracker models: present ones and hidden ones (assumed present)."""
    return {(s.level, s.slot): s.tower_T_block for s in fit.slots if s.state != "missing"}


def _pick_target(fit: TowerFit, blocks: dict[Key, SE3], target: Key | None) -> Key:
    if target is not None:
        if target not in blocks:
            raise InvalidInputError(
                f"target {target[0] + 1},{target[1]}: no block found there in {fit.levels} "
                "levels on the first frame (see tower.json)"
            )
        return target
    key = default_target(blocks, fit.levels)
    if key is None:
        raise InvalidInputError("jenga --track: no centre block in the upper half to track")
    return key


def _draw(image: np.ndarray, tracker: ModelTracker, res: TrackResult) -> bytes:
    import cv2

    vis = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if tracker.camera.has_distortion:
        vis = tracker.camera.undistort_image(vis)
    colour = (80, 220, 80) if not res.lost else (40, 40, 230)
    for a, b in tracker.visible_edges(res.camera_T_object):
        cv2.line(vis, tuple(np.round(a).astype(int)), tuple(np.round(b).astype(int)), colour, 1)
    tag = f"{res.status} q={res.quality:.2f}" + (" re-init" if res.reinitialised else "")
    cv2.putText(vis, tag, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    return cv2.imencode(".png", vis)[1].tobytes()


@staged("camera")
def run_jenga_track(
    source: str | Path | ImageSource | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    camera: PinholeCamera | None = None,
    target: tuple[int, int] | None = None,
    detector: str = "jenga-blocks",
    n_frames: int = 40,
    levels: int | None = None,
) -> PipelineRun[JengaTrack]:
    """Fit the tower on the first frame, then track the target block through the rest.

    Parameters
    ----------
    source : path, optional
        A video or a folder of frames (:func:`~robopercept.io.video.open_source`); None means
        the rendered approach ``approach_sequence(seed, n_frames)`` with truth.
    out : path
        Run directory.
    seed : int
        Seed of the rendered approach.
    progress : callable, optional
        ``progress(stage, done, total)`` per frame.
    camera : PinholeCamera, optional
        The intrinsics; required for a real source.
    target : (int, int), optional
        The block to track as (level from 1 at the bottom, slot 0-2); default: the
        approach's target, or the first centre block of the upper half.
    detector : str
        Instance segmenter for the first frame of a real source.
    n_frames : int
        Frames of the rendered approach (>= 2).
    levels : int, optional
        The tower's number of levels, when known.
    """
    out = Path(out)
    if target is not None and (target[0] < 1 or target[1] not in (0, 1, 2)):
        raise InvalidInputError(
            f"target: expected LEVEL,SLOT with LEVEL >= 1 (from the bottom) and SLOT 0-2, got {target}"
        )
    key0 = None if target is None else (target[0] - 1, target[1])
    seq = None
    if source is None:
        from robopercept.sim.datasets.jenga_approach import approach_sequence

        if n_frames < 2:
            raise InvalidInputError(f"n_frames: expected >= 2, got {n_frames}")
        seq = approach_sequence(seed, frames=n_frames)
        cam = seq.camera
        frames: Any = (
            Frame(seq.image(k), float(k), f"frame_{k:04d}", index=k) for k in range(len(seq))
        )
        source_name = f"rendered approach, seed {seed}, {n_frames} frames"
        total = n_frames
        src = None
    else:
        from robopercept.io.video import open_source

        if camera is None:
            raise InvalidInputError(
                "jenga --track: a real source needs --camera camera.yaml (the intrinsics)"
            )
        cam = camera
        src = open_source(source)
        frames = iter(src)
        source_name = src.name
        total = src.n_frames
    results: list[TrackResult] = []
    secs: list[float] = []
    stamps: list[float] = []
    tracker = None
    fit = None
    key: Key | None = None
    skipped: list[tuple[str, str]] = []
    tries = 0
    for n, fr in enumerate(frames, 1):
        if tuple(cam.size) != fr.size:  # skipped and listed, as robopercept jenga does
            skipped.append(
                (
                    fr.frame_id,
                    f"{fr.size[0]}x{fr.size[1]} px, the camera is {cam.size[0]}x{cam.size[1]}",
                )
            )
            continue
        if tracker is None:
            if seq is not None:
                labels = seq.labels(0)
            else:
                from robopercept.detect.factory import make_detector

                det = make_detector(detector, what="segmenter")(fr)
                labels = labels_from_masks(det, fr.image.shape[:2])
            try:
                fit = fit_tower(labels, cam, levels=levels)
            except RoboperceptError as e:
                # a video may start before the tower is in view: try the next frames
                skipped.append((fr.frame_id, f"tower fit failed ({e})"))
                tries += 1
                if tries >= _MAX_INIT_TRIES or seq is not None:
                    raise InvalidInputError(
                        f"{fr.frame_id}: the tower fit failed on {tries} frame(s), last: {e}"
                    ) from e
                continue
            atomic_write_json(out / "tower.json", tower_record(fit, fr.image, labels, fr.frame_id))
            blocks = _blocks(fit)
            if seq is not None and key0 is None:
                key0 = _nearest(fit, blocks, seq.camera_T_target(0))
            key = _pick_target(fit, blocks, key0)
            model = section_model(blocks, key, 3)
            from robopercept.io.cao import write_cao

            write_cao(
                model,
                out / "tower.cao",
                comment=f"target level {key[0] + 1} slot {key[1]} and 3 levels around, target frame",
            )
            tracker = ModelTracker(model, cam, occluders=context_model(blocks, key, 5, 3))
            t = time.perf_counter()
            res = tracker.init(fr.image, fit.camera_T_tower @ blocks[key])
        else:
            t = time.perf_counter()
            res = tracker.track(fr.image)
        secs.append(time.perf_counter() - t)
        results.append(res)
        stamps.append(fr.stamp)
        atomic_write_bytes(
            out / "frames" / f"{Path(fr.frame_id).stem}.png", _draw(fr.image, tracker, res)
        )
        if progress:
            progress("frames", n, total)
    if tracker is None or fit is None or key is None:
        bad = skipped + (src.bad if src is not None else [])
        raise InvalidInputError(
            f"{source_name}: no readable frame"
            + (f" ({len(bad)} skipped, first: {bad[0][0]}: {bad[0][1]})" if bad else "")
        )
    t_T_key = _blocks(fit)[key]
    truth = None
    if seq is not None:
        truth = _truth_in_fit_frame(seq, results[0].camera_T_object)
    files = _write_outputs(out, results, stamps, secs, t_T_key, truth)
    metrics = _metrics(results, secs, truth)
    meta = run_meta(
        "jenga-track",
        source=source_name,
        detector="rendered instance image" if seq is not None else detector,
        target=[key[0] + 1, key[1]],
        levels=fit.levels,
        base_visible=fit.base_visible,
        bad_frames=[
            {"name": n, "reason": r} for n, r in skipped + (src.bad if src is not None else [])
        ],
    )
    files["metrics"] = write_metrics(out / "metrics.json", metrics, meta)
    warn = None
    if not fit.base_visible and levels is None:
        warn = (
            f"the fitted frame does not show the tower's base: its level numbers (target level "
            f"{key[0] + 1}) are a guess; pass --levels with the tower's level count"
        )
    report = _report(metrics, results, truth, source_name, out, warn)
    files["report"] = report.write(out / "report.html")
    files["tower"] = out / "tower.json"
    files["cao"] = out / "tower.cao"
    status = Status.OK if metrics["lost_frames"] == 0 else Status.QUESTIONABLE
    result = JengaTrack(fit, key, results, t_T_key)
    return PipelineRun(out, metrics, files["report"], files, result, report, status, meta=meta)


def _nearest(fit: TowerFit, blocks: dict[Key, SE3], camera_T_target: SE3) -> Key:
    """The fitted block whose centre is nearest the true target's (camera frame)."""
    want = camera_T_target.translation
    d = {k: np.linalg.norm((fit.camera_T_tower @ T).translation - want) for k, T in blocks.items()}
    return min(d, key=d.__getitem__)


def _truth_in_fit_frame(seq: Any, first: SE3) -> list[SE3]:
    """The truth ``camera_T_target`` per frame in the fit's block convention.

    The fit numbers slots from its own side of the tower, so its target frame can be the true
    block's 180-degree twin; the twin nearer the first estimate is used.
    """
    t0 = seq.camera_T_target(0)
    flip = (first.rotation.inverse() @ (t0 @ _FLIP).rotation).log()
    keep = (first.rotation.inverse() @ t0.rotation).log()
    fix = _FLIP if np.linalg.norm(flip) < np.linalg.norm(keep) else SE3()
    return [seq.camera_T_target(k) @ fix for k in range(len(seq))]


def _write_outputs(
    out: Path,
    results: list[TrackResult],
    stamps: list[float],
    secs: list[float],
    tower_T_target: SE3,
    truth: list[SE3] | None,
) -> dict[str, Path]:
    from robopercept.io.tum import write_tum
    from robopercept.types.trajectory import Trajectory

    ok = [k for k, r in enumerate(results) if not r.lost]
    poses = np.array(
        [(tower_T_target @ results[k].camera_T_object.inverse()).as_tum() for k in ok]
    ).reshape(-1, 7)
    files = {
        "trajectory": write_tum(
            out / "trajectory.tum",
            Trajectory(np.array([stamps[k] for k in ok]), poses, frame_id="tower"),
        )
    }
    rows = ["frame,stamp,status,quality,edges,points,rms_px,reinitialised,ms,err_mm,err_deg"]
    for k, r in enumerate(results):
        em = er = ""
        if truth is not None and not r.lost:
            from robopercept.eval.tracking import pose_error

            e = pose_error(r.camera_T_object, truth[k])
            em, er = f"{1000 * e[0]:.3f}", f"{np.rad2deg(e[1]):.3f}"
        rms = f"{r.rms_px:.3f}" if np.isfinite(r.rms_px) else ""
        rows.append(
            f"{k},{stamps[k]:.6f},{r.status},{r.quality:.3f},{r.edges},{r.points},{rms},"
            f"{int(r.reinitialised)},{1000 * secs[k]:.2f},{em},{er}"
        )
    files["tracking"] = atomic_write_text(out / "tracking.csv", "\n".join(rows) + "\n")
    return files


def _metrics(
    results: list[TrackResult], secs: list[float], truth: list[SE3] | None
) -> dict[str, float]:
    q = np.array([r.quality for r in results])
    m: dict[str, float] = {
        "frames": len(results),
        "lost_frames": int(sum(r.lost for r in results)),
        "reinitialisations": int(sum(r.reinitialised for r in results)),
        "quality_median": float(np.median(q)),
        "track_ms_median": float(np.median(np.array(secs[1:] or secs) * 1000)),
    }
    if truth is not None:
        sc = score_tracking(
            [r.camera_T_object for r in results], truth, [r.lost for r in results]
        ).to_dict()
        for k in ("median_mm", "median_deg", "p90_mm", "p90_deg"):
            v = sc[k]
            m[f"truth_{k}"] = float("nan") if v is None else float(v)
    return m


def _report(
    metrics: dict[str, float],
    results: list[TrackResult],
    truth: list[SE3] | None,
    source: str,
    out: Path,
    warning: str | None = None,
) -> Report:
    report = Report("robopercept jenga --track", meta={"source": source, "frames": len(results)})
    s = report.section("Tracking the target block")
    s.status(
        metrics["lost_frames"] == 0,
        f"{len(results) - int(metrics['lost_frames'])} of {len(results)} frames tracked",
    )
    if warning:
        s.status(False, warning)
    s.table(metrics)
    fig, ax = new_figure(size=(6.0, 2.6))
    k = np.arange(len(results))
    ax.plot(k, [r.quality for r in results], label="quality")
    lost = [i for i, r in enumerate(results) if r.lost]
    if lost:
        ax.plot(lost, [0.0] * len(lost), "rx", label="lost")
    ax.set_xlabel("frame")
    ax.set_ylim(0, 1)
    if truth is not None:
        from robopercept.eval.tracking import pose_error

        err = [
            pose_error(r.camera_T_object, t)[0] * 1000 if not r.lost else np.nan
            for r, t in zip(results, truth, strict=True)
        ]
        ax2 = ax.twinx()
        ax2.plot(k, err, color="C1", label="error (mm)")
        ax2.set_ylabel("error vs truth (mm)")
    ax.legend(loc="upper left", fontsize=7)
    s.figure(save_figure(fig), "tracking quality per frame (and the error against the truth)")
    for name in sorted((out / "frames").glob("*.png"))[:: max(1, len(results) // 4)][:4]:
        s.figure(name.read_bytes(), f"{name.stem}: the tracked model (green), lost (red)")
    return report
