"""Tracking pipeline: frames + detections -> identity-keeping tracks, landmark table, MOT
metrics against ground truth when there is some, annotated frames and a report."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.atomic import atomic_write_bytes
from robopercept.core.errors import InvalidInputError
from robopercept.detect.colorblobs import ColorBlobDetector
from robopercept.eval.mot import evaluate_mot
from robopercept.io.motchallenge import MotTable, read_mot, read_seqinfo, write_mot
from robopercept.pipelines._common import run_meta, write_metrics
from robopercept.track.gt_noise import gt_noise_detections
from robopercept.track.landmarks import LandmarkTable
from robopercept.track.mot import MultiObjectTracker, TrackerConfig
from robopercept.types import Detections, Tracks
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["DETECTORS", "TrackingRun", "run_tracking"]

DETECTORS = ("det", "gt-noise", "blobs")
_IMG_EXT = (".jpg", ".jpeg", ".png", ".bmp")
_VIDEO_EXT = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".mpg", ".mpeg")


@dataclass
class _Source:
    name: str
    frames: Callable[[], Iterator[np.ndarray | None]]
    n_frames: int
    size: tuple[int, int]
    frame_rate: float
    gt: MotTable | None = None
    det: MotTable | None = None
    camera: PinholeCamera | None = None


@dataclass
class TrackingRun:
    metrics: dict[str, float]
    tracks: MotTable
    report_path: Path
    report: Report
    files: dict[str, Path] = field(default_factory=dict)


def _image_dir_source(
    name: str, images: list[Path], rate: float, gt: MotTable | None, det: MotTable | None
) -> _Source:
    import cv2

    first = cv2.imread(str(images[0]))
    if first is None:
        raise InvalidInputError(f"{images[0]}: not a readable image")

    def frames() -> Iterator[np.ndarray | None]:
        for p in images:
            img = cv2.imread(str(p))
            if img is None:
                raise InvalidInputError(f"{p}: not a readable image")
            yield img

    return _Source(name, frames, len(images), (first.shape[1], first.shape[0]), rate, gt, det)


def _open_source(source: str | Path | None, seed: int) -> _Source:
    if source is None:
        from robopercept.sim.crossing import make_crossing_sequence

        seq = make_crossing_sequence(seed=seed)
        cam = PinholeCamera(
            [[500.0, 0, (seq.size[0] - 1) / 2], [0, 500.0, (seq.size[1] - 1) / 2], [0, 0, 1]],
            np.zeros(5),
            seq.size,
            name="crossing",
        )
        return _Source(
            f"simulated crossing (seed {seed})",
            lambda: (img for _, img in seq.frames()),
            seq.n_frames,
            seq.size,
            seq.frame_rate,
            seq.ground_truth(),
            None,
            cam,
        )
    p = Path(source)
    if p.is_file() and p.suffix.lower() in _VIDEO_EXT:
        import cv2

        cap = cv2.VideoCapture(str(p))
        if not cap.isOpened():
            raise InvalidInputError(f"{p}: cannot open the video")
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        rate = cap.get(cv2.CAP_PROP_FPS) or 25.0
        cap.release()

        def frames() -> Iterator[np.ndarray | None]:
            c = cv2.VideoCapture(str(p))
            try:
                while True:
                    ok, img = c.read()
                    if not ok:
                        return
                    yield img
            finally:
                c.release()

        return _Source(p.name, frames, n, (w, h), rate)
    if not p.is_dir():
        raise InvalidInputError(
            f"{p}: expected a video file, an image folder or a MOTChallenge sequence folder"
        )
    info = read_seqinfo(p / "seqinfo.ini")
    img_dir = next(
        (d for d in (p / (info.img_dir if info else "img1"), p / "img1", p / "img") if d.is_dir()),
        p,
    )
    images = sorted(f for f in img_dir.iterdir() if f.suffix.lower() in _IMG_EXT)
    if not images:
        raise InvalidInputError(f"{p}: no images found (looked in {img_dir})")
    gt = read_mot(p / "gt" / "gt.txt") if (p / "gt" / "gt.txt").exists() else None
    det_file = next((f for f in (p / "det" / "det.txt", img_dir / "det.txt") if f.exists()), None)
    det = read_mot(det_file) if det_file else None
    src = _image_dir_source(
        info.name if info else p.name, images, info.frame_rate if info else 25.0, gt, det
    )
    if (p / "camera.yaml").exists():
        from robopercept.camera import load_camera

        src.camera = load_camera(p / "camera.yaml")
    return src


def _detections(
    src: _Source, detector: str, seed: int, miss: float, jitter: float, fp: float
) -> Callable[[int, np.ndarray | None], Detections]:
    if detector == "det":
        if src.det is None:
            raise InvalidInputError(
                f"{src.name}: detector 'det' needs public detections (det/det.txt)"
            )
        by = src.det.by_frame()
        d = src.det
        return lambda f, _img: (
            Detections(d.xyxy[by.get(f, [])], score=np.clip(d.conf[by.get(f, [])], 0, None))
            if f in by
            else Detections.empty()
        )
    if detector == "gt-noise":
        if src.gt is None:
            raise InvalidInputError(
                f"{src.name}: detector 'gt-noise' needs ground truth (gt/gt.txt)"
            )
        dets = gt_noise_detections(src.gt, src.n_frames, src.size, miss, jitter, fp, seed)
        return lambda f, _img: dets[f - 1] if f <= len(dets) else Detections.empty()
    if detector == "blobs":
        blob = ColorBlobDetector()
        return lambda _f, img: blob.detect(img) if img is not None else Detections.empty()
    if detector in ("hog", "haar") or detector.startswith("onnx:"):
        from robopercept.detect.dnn import OnnxDetector
        from robopercept.detect.person import HaarDetector, HogPersonDetector

        model = (
            HogPersonDetector()
            if detector == "hog"
            else HaarDetector("fullbody")
            if detector == "haar"
            else OnnxDetector(detector[5:])
        )
        return lambda _f, img: model.detect(img) if img is not None else Detections.empty()
    raise InvalidInputError(
        f"detector: expected one of {', '.join(DETECTORS)}, hog, haar or onnx:MODEL.onnx, got {detector!r}"
    )


def _annotate(img: np.ndarray, tracks: Tracks) -> np.ndarray:
    import cv2

    out = img.copy()
    for k in range(len(tracks)):
        tid = int(tracks.track_id[k])
        color = tuple(
            int(c)
            for c in cv2.cvtColor(np.uint8([[[(tid * 37) % 180, 230, 255]]]), cv2.COLOR_HSV2BGR)[
                0, 0
            ]
        )
        x1, y1, x2, y2 = np.round(tracks.xyxy[k]).astype(int)
        cv2.rectangle(out, (x1, y1), (x2, y2), color, 2)
        cv2.putText(
            out,
            str(tid),
            (x1, max(12, y1 - 4)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            color,
            1,
            cv2.LINE_AA,
        )
    return out


def run_tracking(
    source: str | Path | None,
    out: str | Path,
    detector: str = "blobs",
    seed: int = 0,
    miss: float = 0.05,
    jitter: float = 2.0,
    false_positives: float = 2.0,
    config: TrackerConfig | None = None,
    frame_every: int = 25,
    progress: Callable[[int, int], None] | None = None,
) -> TrackingRun:
    """Track objects in ``source`` (None: the simulated crossing sequence) and write
    ``tracks.txt``, ``landmarks.csv``, ``frames/``, ``metrics.json`` and ``report.html``."""
    import cv2

    out = Path(out)
    src = _open_source(source, seed)
    det_fn = _detections(src, detector, seed, miss, jitter, false_positives)
    tracker = MultiObjectTracker(config, frame_rate=src.frame_rate)
    table = LandmarkTable(src.camera)
    frames_out, tracks_out, rows = [], [], []
    files: dict[str, Path] = {}
    samples: list[tuple[int, bytes]] = []
    n_live_max = 0
    for f, img in enumerate(src.frames(), 1):
        dets = det_fn(f, img)
        tr = tracker.update(dets, img)
        n_live_max = max(n_live_max, tracker.num_live)
        frames_out.append(f)
        tracks_out.append(tr)
        table.add(f, (f - 1) / src.frame_rate, tr)
        rows += [(f, int(tr.track_id[k]), *tr.xyxy[k]) for k in range(len(tr))]
        if img is not None and frame_every > 0 and (f - 1) % frame_every == 0:
            _, buf = cv2.imencode(".png", _annotate(img, tr))
            files[f"frame{f}"] = atomic_write_bytes(
                out / "frames" / f"frame_{f:06d}.png", buf.tobytes()
            )
            if len(samples) < 3 and f > 1:
                samples.append((f, buf.tobytes()))
        if progress:
            progress(f, src.n_frames)
    files["tracks"] = write_mot(out / "tracks.txt", frames_out, tracks_out)
    files["landmarks"] = table.write(out / "landmarks.csv")
    r = np.array(rows, dtype=np.float64).reshape(-1, 6)
    result = MotTable(
        r[:, 0].astype(np.int64),
        r[:, 1].astype(np.int64),
        r[:, 2:6],
        np.ones(len(r)),
        np.ones(len(r), dtype=np.int64),
        np.ones(len(r)),
    )
    metrics: dict[str, float] = {
        "frames": len(frames_out),
        "tracks": len(np.unique(result.id)),
        "max_live_tracks": n_live_max,
    }
    if src.gt is not None:
        metrics.update(evaluate_mot(src.gt, result, len(frames_out)))
    meta = run_meta(
        "track",
        source=src.name,
        detector=detector,
        seed=seed,
        frame_rate=src.frame_rate,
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
    ax.set_xlim(0, src.size[0])
    ax.set_ylim(src.size[1], 0)
    ax.set_aspect("equal")
    ax.set_title("Track centres (one colour per identity)")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    s.figure(save_figure(fig), "Trajectories of the track centres")
    if src.gt is not None:
        fig, ax = new_figure(size=(7.0, 3.0))
        ax.plot(
            np.bincount(src.gt.frame[src.gt.conf != 0], minlength=len(frames_out) + 1)[1:],
            label="ground truth",
        )
        ax.plot(np.bincount(result.frame, minlength=len(frames_out) + 1)[1:], label="tracks")
        ax.set_xlabel("frame")
        ax.set_ylabel("objects")
        ax.legend()
        s.figure(save_figure(fig), "Objects per frame")
    for f, png in samples:
        s.figure(png, f"frame {f}")
    path = report.write(out / "report.html")
    files["report"] = path
    return TrackingRun(metrics, result, path, report, files)
