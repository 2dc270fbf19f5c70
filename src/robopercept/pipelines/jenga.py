"""Jenga tower perception: ``robopercept jenga [PHOTO|VIDEO|DIR] --camera camera.yaml``.

Each frame is segmented into block masks (the bundled ``jenga-blocks`` segmenter, or any
instance segmenter by name or ONNX path), and the tower is fitted to the masks
(:func:`robopercept.pose.tower.fit_tower`): its pose, its levels, and per slot whether the
block is present, missing or hidden, and how far it is pushed out. The default source is a
set of rendered towers (dataset seed ``900 + seed``, disjoint from the segmenter's training,
validation and test seeds) scored against their truth.

Outputs: ``tower.json`` (the first frame; levels numbered from the bottom, 1-based; per slot
``state``, ``present``, ``displaced_m``, colour, mask polygon and ``tower_T_block``),
``towers/<frame>.json`` for every frame, ``tower.cao`` (the target block and its
neighbourhood, ViSP format, in the target's frame) when a target is given or the source is
simulated, ``trajectory.tum`` (the camera in the tower frame per fitted frame: per-frame fits,
there is no temporal tracker yet), ``frames/`` (annotated), ``metrics.json`` and
``report.html``.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.atomic import atomic_write_bytes, atomic_write_json
from robopercept.core.errors import InvalidInputError, RoboperceptError
from robopercept.core.status import Status
from robopercept.eval.tower import TowerScore, match_masks, score_tower
from robopercept.geometry import SE3
from robopercept.io.video import ImageSource, open_source
from robopercept.pipelines._common import PipelineRun, Progress, run_meta, staged, write_metrics
from robopercept.pose.tower import TowerFit, fit_tower
from robopercept.types.detections import Detections
from robopercept.types.frame import Frame
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["JengaFrame", "JengaResult", "labels_from_masks", "run_jenga", "tower_record"]

_SIM_SEED = 900


@dataclass
class JengaFrame:
    """One frame's fit (``fit`` None and ``error`` set when it failed) and its timings."""

    frame_id: str
    stamp: float
    fit: TowerFit | None
    error: str | None
    n_masks: int
    segment_ms: float
    fit_s: float
    record: dict[str, Any] = field(default_factory=dict)


@dataclass
class JengaResult:
    """Every frame's fit, and the target slot (0-based level) if any."""

    frames: list[JengaFrame]
    target: tuple[int, int] | None


def labels_from_masks(det: Detections, shape: tuple[int, int]) -> np.ndarray:
    """An instance image ``(H, W)`` int32 from detections' masks (label ``i + 1`` = row ``i``).

    Where masks overlap the higher-scoring one wins.
    """
    lab = np.zeros(shape, np.int32)
    if det.mask is None or len(det) == 0:
        return lab
    if det.mask.shape[1:] != tuple(shape):
        raise InvalidInputError(f"detections: masks {det.mask.shape[1:]}, image {tuple(shape)}")
    for i in np.argsort(det.score, kind="stable"):
        lab[det.mask[i]] = i + 1
    return lab


def _polygon(mask: np.ndarray) -> list[list[int]]:
    import cv2

    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not cs:
        return []
    c = max(cs, key=cv2.contourArea)
    c = cv2.approxPolyDP(c, 1.0, True)
    return [[int(p[0][0]), int(p[0][1])] for p in c]


def _pose_json(T: SE3) -> list[list[float]]:
    return [[round(float(v), 6) for v in row] for row in T.as_matrix()]


def tower_record(
    fit: TowerFit, image: np.ndarray, labels: np.ndarray, frame_id: str
) -> dict[str, Any]:
    """The ``tower.json`` record of a fit: levels from 1 at the bottom, slots 0-2."""
    levels = []
    for lv in range(fit.levels):
        slots = []
        for s in (fit.slot(lv, k) for k in range(3)):
            rec: dict[str, Any] = {
                "slot": s.slot,
                "state": s.state,
                "present": {"present": True, "missing": False}.get(s.state),
                "displaced_m": None if s.push_m is None else round(float(s.push_m), 4),
                "visible_px": s.visible_px,
                "tower_T_block": _pose_json(s.tower_T_block),
            }
            if s.mask is not None:
                m = labels == s.mask
                bgr = image[m].mean(0) if image.ndim == 3 else np.repeat(image[m].mean(), 3)
                rec["colour_bgr"] = [round(float(v), 1) for v in bgr]
                rec["mask_iou"] = round(s.iou, 3)
                rec["polygon"] = _polygon(m)
            slots.append(rec)
        levels.append({"level": lv + 1, "slots": slots})
    return {
        "frame": frame_id,
        "status": str(fit.status),
        "levels_found": fit.levels,
        # False: the image does not show the tower ending there (runs out of the frame, hidden);
        # without the base the level numbers are a guess unless --levels was given
        "base_visible": fit.base_visible,
        "top_visible": fit.top_visible,
        "agreement": round(fit.agreement, 4),
        "camera_T_tower": _pose_json(fit.camera_T_tower),
        "levels": levels,
    }


@dataclass
class _Sample:
    frame: Frame
    camera: PinholeCamera
    truth: Any = None  # a JengaSample


def _sim_frames(n: int, seed: int) -> Iterator[_Sample]:
    from robopercept.sim.datasets.jenga import render_jenga

    for i in range(n):
        s = render_jenga(_SIM_SEED + seed, i)
        yield _Sample(Frame(s.image, float(i), f"tower_{i:03d}", index=i), s.camera, s)


def _real_frames(src: ImageSource, camera: PinholeCamera) -> Iterator[_Sample]:
    for fr in src:
        if tuple(camera.size) != fr.size:
            src.bad.append(
                (
                    fr.frame_id,
                    f"{fr.size[0]}x{fr.size[1]} px, but the camera is "
                    f"{camera.size[0]}x{camera.size[1]}",
                )
            )
            continue
        yield _Sample(fr, camera)


def _annotated(
    image: np.ndarray, fit: TowerFit | None, labels: np.ndarray, camera: PinholeCamera
) -> bytes:
    """The annotated frame, as PNG bytes.

    Each assigned mask's outline (green; orange when pushed >= 4 mm) with ``level.slot``,
    missing slots' model outlines in red, unexplained masks filled red.
    """
    import cv2

    from robopercept.pose.boxes import box_corners
    from robopercept.pose.tower import BLOCK

    vis = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if fit is None:
        return cv2.imencode(".png", vis)[1].tobytes()
    assigned = {s.mask for s in fit.slots if s.mask is not None}
    overlay = vis.copy()
    for lab in np.unique(labels[labels > 0]):
        if lab not in assigned:
            overlay[labels == lab] = (0, 0, 255)
    vis = cv2.addWeighted(overlay, 0.45, vis, 0.55, 0)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for s in fit.slots:
        if s.state == "missing":
            T = (fit.camera_T_tower @ s.tower_T_block).as_matrix()[None]
            uv, ok = camera.project(box_corners(T, (np.array(BLOCK) / 2)[None])[0])
            if ok.all():
                hull = cv2.convexHull(uv.astype(np.float32)).astype(np.int32)
                cv2.polylines(vis, [hull], True, (40, 40, 230), 1, cv2.LINE_AA)
        elif s.mask is not None:
            m = (labels == s.mask).astype(np.uint8)
            cs, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            pushed = s.push_m is not None and abs(s.push_m) >= 0.004
            cv2.drawContours(vis, cs, -1, (0, 165, 255) if pushed else (80, 220, 80), 1)
            ys, xs = np.nonzero(m)
            cv2.putText(
                vis,
                f"{s.level + 1}.{s.slot}",
                (int(xs.mean()) - 8, int(ys.mean()) + 3),
                font,
                0.3,
                (255, 255, 255),
                1,
                cv2.LINE_AA,
            )
    return cv2.imencode(".png", vis)[1].tobytes()


@staged("camera")
def run_jenga(
    source: str | Path | int | ImageSource | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    camera: str | Path | PinholeCamera | None = None,
    target: tuple[int, int] | None = None,
    detector: str = "jenga-blocks",
    n_frames: int = 3,
    levels: int | None = None,
) -> PipelineRun[JengaResult]:
    """Fit the tower in every frame and write ``tower.json`` and the report.

    Parameters
    ----------
    source : path, camera index or ImageSource, optional
        Anything :func:`~robopercept.io.video.open_source` opens; None means ``n_frames``
        rendered towers with truth.
    out : path
        Run directory.
    seed : int
        Seed of the rendered towers (dataset seed ``900 + seed``).
    progress : callable, optional
        ``progress(stage, done, total)`` per frame.
    camera : path or PinholeCamera, optional
        The camera's intrinsics (``robopercept calibrate``'s YAML); required for a real source.
    target : (int, int), optional
        The target block as (level from 1 at the bottom, slot 0-2): its neighbourhood is
        written as ``tower.cao``.
    detector : str
        Instance segmenter: a bundled model name or an ONNX path.
    n_frames : int
        Rendered towers of the default source.
    levels : int, optional
        The tower's number of levels when known.
    """
    from robopercept.detect.factory import make_detector

    out = Path(out)
    seg = make_detector(detector, what="segmenter")
    src: ImageSource | None = None
    if source is None:
        if n_frames < 1:
            raise InvalidInputError(f"n_frames: expected >= 1, got {n_frames}")
        samples: Iterator[_Sample] = _sim_frames(n_frames, seed)
        source_name = f"rendered towers, dataset seed {_SIM_SEED + seed}, {n_frames} frames"
        total = n_frames
    else:
        if camera is None:
            raise InvalidInputError(
                "jenga: a real source needs --camera camera.yaml (the intrinsics; "
                "`robopercept calibrate` writes one): the tower's pose is metric"
            )
        from robopercept.camera import load_camera

        cam = camera if isinstance(camera, PinholeCamera) else load_camera(camera)
        if not isinstance(cam, PinholeCamera):
            raise InvalidInputError(
                f"--camera: the tower fit needs a pinhole (plumb_bob) model, got {type(cam).__name__}"
            )
        src = open_source(source)
        samples = _real_frames(src, cam)
        source_name = src.name
        total = src.n_frames
    if target is not None and (target[0] < 1 or target[1] not in (0, 1, 2)):
        raise InvalidInputError(
            f"target: expected LEVEL,SLOT with LEVEL >= 1 (from the bottom) and SLOT 0-2, got {target}"
        )
    frames: list[JengaFrame] = []
    scores: list[TowerScore] = []
    pngs: list[tuple[str, bytes]] = []
    for n, smp in enumerate(samples, 1):
        fr = smp.frame
        t0 = time.perf_counter()
        det = seg(fr)
        t1 = time.perf_counter()
        labels = labels_from_masks(det, fr.image.shape[:2])
        fit, err = None, None
        try:
            fit = fit_tower(labels, smp.camera, levels=levels)
        except RoboperceptError as e:
            err = str(e)
        t2 = time.perf_counter()
        jf = JengaFrame(fr.frame_id, fr.stamp, fit, err, len(det), 1000 * (t1 - t0), t2 - t1)
        if fit is not None:
            jf.record = tower_record(fit, fr.image, labels, fr.frame_id)
            atomic_write_json(out / "towers" / f"{Path(fr.frame_id).stem}.json", jf.record)
            if smp.truth is not None:
                scores.append(score_tower(fit, smp.truth, match_masks(labels, smp.truth.instance)))
        png = _annotated(fr.image, fit, labels, smp.camera)
        atomic_write_bytes(out / "frames" / f"{Path(fr.frame_id).stem}.png", png)
        if len(pngs) < 4:
            pngs.append((fr.frame_id, png))
        frames.append(jf)
        if progress:
            progress("frames", n, total)
    if not frames:
        bad = src.bad if src is not None else []
        raise InvalidInputError(
            f"{source_name}: no readable frame"
            + (f" ({len(bad)} skipped, first: {bad[0][0]}: {bad[0][1]})" if bad else "")
        )
    fitted = [f for f in frames if f.fit is not None]
    tgt = None
    files: dict[str, Path] = {}
    if fitted:
        files["tower"] = atomic_write_json(out / "tower.json", fitted[0].record)
        files["cao"], tgt = _write_target(out, fitted[0].fit, target, source is None)
        files["trajectory"] = _write_trajectory(out, fitted)
    files = {k: v for k, v in files.items() if v is not None}
    metrics = _metrics(frames, scores, src)
    meta = run_meta(
        "jenga",
        source=source_name,
        detector=detector,
        target=None if tgt is None else [tgt[0] + 1, tgt[1]],
        failed=[{"frame": f.frame_id, "error": f.error} for f in frames if f.fit is None],
        bad_frames=[{"name": n, "reason": r} for n, r in (src.bad if src is not None else [])],
    )
    files["metrics"] = write_metrics(out / "metrics.json", metrics, meta)
    result = JengaResult(frames, tgt)
    report = _report(metrics, frames, pngs, source_name)
    files["report"] = report.write(out / "report.html")
    status = Status.OK if len(fitted) == len(frames) else Status.QUESTIONABLE
    return PipelineRun(out, metrics, files["report"], files, result, report, status, meta=meta)


def _write_target(
    out: Path, fit: TowerFit, target: tuple[int, int] | None, simulated: bool
) -> tuple[Path | None, tuple[int, int] | None]:
    """``tower.cao`` of the target's neighbourhood.

    The target is the user's, or for a simulated tower the first present centre block from
    the middle level up.
    """
    from robopercept.io.cao import write_cao
    from robopercept.pose.jenga import default_target, target_model

    present: dict[tuple[int, int], SE3] = {
        (s.level, s.slot): s.tower_T_block for s in fit.slots if s.state == "present"
    }
    if target is not None:
        key = (target[0] - 1, target[1])
        if key not in present:
            raise InvalidInputError(
                f"target {target[0]},{target[1]}: no block found there in "
                f"{fit.levels} levels (see tower.json)"
            )
    elif simulated:
        key = default_target(present, fit.levels)
        if key is None:
            return None, None
    else:
        return None, None
    path = write_cao(
        target_model(present, key),
        out / "tower.cao",
        comment=f"target level {key[0] + 1} slot {key[1]} and its neighbourhood, target frame",
    )
    return path, key


def _write_trajectory(out: Path, fitted: list[JengaFrame]) -> Path:
    from robopercept.io.tum import write_tum
    from robopercept.types.trajectory import Trajectory

    poses = np.array([f.fit.camera_T_tower.inverse().as_tum() for f in fitted if f.fit])
    stamps = np.array([f.stamp for f in fitted])
    order = np.argsort(stamps, kind="stable")
    return write_tum(
        out / "trajectory.tum", Trajectory(stamps[order], poses[order], frame_id="tower")
    )


def _metrics(
    frames: list[JengaFrame], scores: list[TowerScore], src: ImageSource | None
) -> dict[str, float]:
    fitted = [f for f in frames if f.fit is not None]
    m: dict[str, float] = {
        "frames": len(frames),
        "frames_fitted": len(fitted),
        "bad_frames": src.bad_frames if src is not None else 0,
        "segment_ms_median": float(np.median([f.segment_ms for f in frames])),
        "fit_s_median": float(np.median([f.fit_s for f in frames])),
        "masks_median": float(np.median([f.n_masks for f in frames])),
    }
    if fitted:
        m["agreement_median"] = float(np.median([f.fit.agreement for f in fitted if f.fit]))
        m["outline_px_median"] = float(np.median([f.fit.outline_px for f in fitted if f.fit]))
        m["levels_found_first"] = fitted[0].fit.levels if fitted[0].fit else 0
        m["base_not_visible_frames"] = sum(not f.fit.base_visible for f in fitted if f.fit)
        states = [s.state for f in fitted if f.fit for s in f.fit.slots]
        for st in ("present", "missing", "unknown"):
            m[f"slots_{st}"] = states.count(st)
    if scores:
        m["truth_rot_deg_median"] = float(np.median([s.rot_deg for s in scores]))
        m["truth_trans_mm_median"] = float(np.median([s.trans_mm for s in scores]))
        m["truth_levels_correct"] = sum(s.levels_ok for s in scores) / len(scores)
        vis = sum(s.visible for s in scores)
        m["truth_slots_correct"] = sum(s.assigned for s in scores) / max(vis, 1)
        miss = sum(s.missing_findable for s in scores)
        m["truth_missing_recall"] = (
            sum(s.missing_found for s in scores) / miss if miss else float("nan")
        )
        m["truth_missing_false"] = sum(s.missing_false for s in scores)
        pe = [1000 * abs(t - v) for s in scores for t, v in s.pushes if v is not None]
        m["truth_push_err_mm_median"] = float(np.median(pe)) if pe else float("nan")
        m["truth_pushes_measured"] = len(pe)
        m["truth_pushes"] = sum(len(s.pushes) for s in scores)
    return m


def _report(
    metrics: dict[str, float], frames: list[JengaFrame], pngs: list[tuple[str, bytes]], source: str
) -> Report:
    report = Report("robopercept jenga", meta={"source": source, "frames": len(frames)})
    s = report.section("Jenga tower: levels, slots, missing and pushed blocks")
    ok = metrics["frames_fitted"] == metrics["frames"]
    s.status(ok, f"{int(metrics['frames_fitted'])} of {int(metrics['frames'])} frames fitted")
    cut = int(metrics.get("base_not_visible_frames", 0))
    if cut:
        s.status(
            False,
            f"{cut} frame(s) do not show the tower's base: their level numbers are a guess "
            "(pass --levels with the tower's level count)",
        )
    s.table(metrics)
    fitted = [f for f in frames if f.fit is not None]
    if fitted and fitted[0].fit is not None:
        fit = fitted[0].fit
        code = {"present": 0, "unknown": 1, "missing": 2}
        grid = np.array(
            [[code[fit.slot(lv, k).state] for k in range(3)] for lv in range(fit.levels)]
        )
        fig, ax = new_figure(size=(3.2, 0.25 * fit.levels + 1.2))
        from matplotlib.colors import ListedColormap

        ax.imshow(
            grid,
            origin="lower",
            cmap=ListedColormap(["#50c850", "#a0a0a0", "#e62828"]),
            vmin=0,
            vmax=2,
            aspect="auto",
        )
        for lv in range(fit.levels):
            for k in range(3):
                p = fit.slot(lv, k).push_m
                if p is not None and abs(p) >= 0.004:
                    ax.text(k, lv, f"{1000 * p:+.0f}", ha="center", va="center", fontsize=6)
        ax.set_xticks([0, 1, 2])
        ax.set_yticks(range(fit.levels), [str(i + 1) for i in range(fit.levels)], fontsize=6)
        ax.set_xlabel("slot")
        ax.set_ylabel("level")
        s.figure(
            save_figure(fig),
            f"{fitted[0].frame_id}: green present, grey hidden, red missing; numbers: push (mm)",
        )
    for name, png in pngs:
        s.figure(
            png,
            f"{name}: model outlines (green present, orange pushed, red missing); red fill: unexplained masks",
        )
    return report
