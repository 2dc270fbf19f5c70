"""Tracking pipeline: frames + detections -> identity-keeping tracks, landmark table, MOT
metrics against ground truth when there is some, annotated frames and a report."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.atomic import atomic_write_bytes, atomic_write_text
from robopercept.core.errors import InvalidInputError
from robopercept.detect.factory import make_detector
from robopercept.eval.mot import evaluate_mot
from robopercept.io.motchallenge import MotTable, read_mot, write_mot
from robopercept.io.video import ImageSource, open_source
from robopercept.pipelines._common import PipelineRun, Progress, run_meta, staged, write_metrics
from robopercept.track.gt_noise import gt_noise_detections
from robopercept.track.landmarks import LandmarkTable
from robopercept.track.mot import MultiObjectTracker, TrackerConfig
from robopercept.types import Detections, Frame, Tracks
from robopercept.viz import Report, new_figure, save_figure
from robopercept.viz.annotate import draw_boxes, id_colour

__all__ = ["DETECTORS", "crossing_source", "run_tracking"]

DETECTORS = ("det", "gt-noise", "blobs")


def crossing_source(seed: int = 0) -> ImageSource:
    """The embedded default of ``track``: the simulated crossing sequence.

    An ImageSource with its frames, a 500 px camera and MOTChallenge ground truth.
    """
    from robopercept.sim.crossing import make_crossing_sequence

    seq = make_crossing_sequence(seed=seed)
    cam = PinholeCamera(
        [[500.0, 0, (seq.size[0] - 1) / 2], [0, 500.0, (seq.size[1] - 1) / 2], [0, 0, 1]],
        np.zeros(5),
        seq.size,
        name="crossing",
    )
    return ImageSource.from_frames(
        f"simulated crossing (seed {seed})",
        lambda: (
            Frame(img, (f - 1) / seq.frame_rate, f"frame_{f:06d}", cam, f)
            for f, img in seq.frames()
        ),
        seq.n_frames,
        seq.frame_rate,
        gt=seq.ground_truth(),
        camera=cam,
        size=seq.size,
    )


def _detection_file(src: ImageSource, detector: str) -> MotTable | None:
    """The MOTChallenge detections ``detector`` names: ``det`` (the sequence's det/det.txt) or
    a path to a det.txt-format file; None for any other detector."""
    if detector == "det":
        if src.det is None:
            raise InvalidInputError(
                f"{src.name}: detector 'det' needs public detections (det/det.txt)"
            )
        return src.det
    if detector.endswith((".txt", ".csv")):
        return read_mot(detector)
    return None


def _detections(
    src: ImageSource,
    detector: str,
    seed: int,
    miss: float,
    jitter: float,
    fp: float,
    d: MotTable | None,
) -> Callable[[Frame], Detections]:
    """Per-frame detections: from a detection file (``det`` or a path), noisy ground truth
    (``gt-noise``) or a detector from :func:`~robopercept.detect.factory.make_detector`; ``d``
    is the detection file :func:`_detection_file` read for ``detector`` (None: not a file)."""
    if d is not None:
        by = d.by_frame()
        return lambda fr: (
            Detections(d.xyxy[by[fr.index]], score=d.conf[by[fr.index]])
            if fr.index in by
            else Detections.empty()
        )
    if detector == "gt-noise":
        if src.gt is None:
            raise InvalidInputError(
                f"{src.name}: detector 'gt-noise' needs ground truth (gt/gt.txt)"
            )
        dets = gt_noise_detections(src.gt, src.n_frames, src.first_size(), miss, jitter, fp, seed)
        return lambda fr: dets[fr.index - 1] if fr.index <= len(dets) else Detections.empty()
    try:
        return make_detector(detector, what="detector")
    except InvalidInputError:
        raise InvalidInputError(
            f"detector: expected one of {', '.join(DETECTORS)}, hog, haar or onnx:MODEL.onnx, got {detector!r}"
        ) from None


def _annotate(img: np.ndarray, tracks: Tracks) -> np.ndarray:
    """The frame with each track's box and id in its identity colour."""
    ids = [int(t) for t in tracks.track_id]
    return draw_boxes(img, tracks.xyxy, [str(t) for t in ids], [id_colour(t) for t in ids])


def _clip_to_image(d: Detections, size: tuple[int, int]) -> tuple[Detections, int]:
    """Boxes clipped to the image; boxes with no area inside it dropped (and counted): public
    detection files hold such rows, and tracking them costs accuracy (reliability D31)."""
    if not len(d):
        return d, 0
    w, h = size
    xy = d.xyxy.copy()
    xy[:, [0, 2]] = np.clip(xy[:, [0, 2]], 0, w)
    xy[:, [1, 3]] = np.clip(xy[:, [1, 3]], 0, h)
    keep = (xy[:, 2] > xy[:, 0]) & (xy[:, 3] > xy[:, 1])
    if keep.all() and np.array_equal(xy, d.xyxy):
        return d, 0
    out = d[keep]
    out.xyxy = xy[keep]
    return out, int((~keep).sum())


@staged()
def run_tracking(
    source: str | Path | int | ImageSource | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    detector: str = "blobs",
    miss: float = 0.05,
    jitter: float = 2.0,
    false_positives: float = 2.0,
    config: TrackerConfig | None = None,
    frame_every: int = 25,
    topic: str | None = None,
) -> PipelineRun[MotTable]:
    """Track objects and write ``tracks.txt``, ``landmarks.csv``, ``frames/``, metrics, report.

    ``run.result`` holds the tracks (MOTChallenge table); frames in ``tracks.txt`` are the
    source's frame indices, and ``frame_ids.txt`` maps them to file names.

    Parameters
    ----------
    source : path, camera index or ImageSource, optional
        Anything :func:`~robopercept.io.video.open_source` takes (a MOTChallenge folder brings
        its ground truth and public detections); None means the simulated crossing sequence.
    out : path
        Run directory.
    seed : int
        Seed of the default sequence and of ``gt-noise`` detections.
    progress : callable, optional
        ``progress(stage, done, total)`` per frame.
    detector : str
        ``det`` (the sequence's det.txt), a path to a MOTChallenge det.txt-format file,
        ``gt-noise`` (ground truth with ``miss`` fraction
        missed, ``jitter`` px corner noise and ``false_positives`` per frame), or a detector
        name of :func:`~robopercept.detect.factory.make_detector`.
    config : TrackerConfig, optional
        Tracker thresholds.
    frame_every : int
        Write an annotated frame every N frames (0: none).
    topic : str, optional
        The image topic when ``source`` is a ROS bag (``[ros]`` extra).
    """
    import cv2

    out = Path(out)
    src = crossing_source(seed) if source is None else open_source(source, topic=topic)
    det_file = _detection_file(src, detector)  # read once: its scores are the reference too
    det_fn = _detections(src, detector, seed, miss, jitter, false_positives, det_file)
    # a detection file's own scores define its confidence scale (TrackerConfig.score_scale)
    tracker = MultiObjectTracker(
        config,
        frame_rate=src.frame_rate,
        score_reference=None if det_file is None or not len(det_file) else det_file.conf,
    )
    table = LandmarkTable(src.camera)
    frames_out, tracks_out, frame_ids = [], [], []
    files: dict[str, Path] = {}
    samples: list[tuple[int, bytes]] = []
    n_live_max = outside = 0
    size = src.size
    for fr in src:
        f, img = fr.index, fr.image
        size = size or fr.size
        frame_ids.append(f"{f} {fr.frame_id}")
        dets, dropped = _clip_to_image(det_fn(fr), fr.size)
        outside += dropped
        tr = tracker.update(dets, img)
        n_live_max = max(n_live_max, tracker.num_live)
        frames_out.append(f)
        tracks_out.append(tr)
        table.add(f, (f - 1) / src.frame_rate, tr)
        if frame_every > 0 and (f - 1) % frame_every == 0:
            _, buf = cv2.imencode(".png", _annotate(img, tr))
            files[f"frame{f}"] = atomic_write_bytes(
                out / "frames" / f"frame_{f:06d}.png", buf.tobytes()
            )
            if len(samples) < 3 and f > 1:
                samples.append((f, buf.tobytes()))
        if progress:
            progress("tracking", f, src.n_frames)
    if not frames_out:
        raise InvalidInputError(
            f"{src.name}: no readable frame"
            + (
                f" ({src.bad_frames} unreadable, first: {src.bad[0][0]}: {src.bad[0][1]})"
                if src.bad
                else ""
            )
        )
    files["tracks"] = write_mot(out / "tracks.txt", frames_out, tracks_out)
    files["frame_ids"] = atomic_write_text(out / "frame_ids.txt", "\n".join(frame_ids) + "\n")
    files["landmarks"] = table.write(out / "landmarks.csv")
    result = MotTable.from_tracks(frames_out, tracks_out)
    metrics: dict[str, float] = {
        "frames": len(frames_out),
        "bad_frames": src.bad_frames,
        "detections_outside_image": outside,
        "detections_over_cap": tracker.dropped_detections,
        "duplicate_detections": tracker.duplicate_detections,
        "tracks": len(np.unique(result.id)),
        "max_live_tracks": n_live_max,
    }
    if src.gt is not None:
        metrics.update(evaluate_mot(src.gt, result, max(frames_out)))
    meta = run_meta(
        "track",
        source=src.name,
        detector=detector,
        seed=seed,
        frame_rate=src.frame_rate,
        bad_frames=[{"name": n, "reason": r} for n, r in src.bad],
        gt_noise={"miss": miss, "jitter_px": jitter, "false_positives_per_frame": false_positives}
        if detector == "gt-noise"
        else None,
    )
    files["metrics"] = write_metrics(out / "metrics.json", metrics, meta)

    report = Report(
        "robopercept track", meta={"source": src.name, "detector": detector, "seed": seed}
    )
    s = report.section("Multi-object tracking")
    s.text(f"{src.name}: {len(frames_out)} frames at {src.frame_rate:g} fps, detector {detector}.")
    show = {
        k: v
        for k, v in metrics.items()
        if k
        in (
            "mota",
            "motp",
            "idf1",
            "hota",
            "deta",
            "assa",
            "id_switches",
            "fragmentations",
            "fp",
            "fn",
            "mostly_tracked",
            "mostly_lost",
            "frames",
            "tracks",
            "num_gt_ids",
        )
    }
    s.table(show)
    fig, ax = new_figure(size=(7.0, 5.0))
    for tid in np.unique(result.id):
        m = result.id == tid
        c = 0.5 * (result.xyxy[m, :2] + result.xyxy[m, 2:])
        ax.plot(c[:, 0], c[:, 1], "-", lw=1.2, label=str(tid))
    ax.set_xlim(0, size[0])
    ax.set_ylim(size[1], 0)
    ax.set_aspect("equal")
    ax.set_title("Track centres (one colour per identity)")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    s.figure(save_figure(fig), "Trajectories of the track centres")
    if src.gt is not None:
        fig, ax = new_figure(size=(7.0, 3.0))
        ax.plot(
            np.bincount(src.gt.frame[src.gt.conf != 0], minlength=max(frames_out) + 1)[1:],
            label="ground truth",
        )
        ax.plot(np.bincount(result.frame, minlength=max(frames_out) + 1)[1:], label="tracks")
        ax.set_xlabel("frame")
        ax.set_ylabel("objects")
        ax.legend()
        s.figure(save_figure(fig), "Objects per frame")
    for f, png in samples:
        s.figure(png, f"frame {f}")
    path = report.write(out / "report.html")
    files["report"] = path
    return PipelineRun(out, metrics, path, files, result, report, truth=src.gt, meta=meta)
