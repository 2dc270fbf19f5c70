"""Label conversion and inspection.

``robopercept convert`` (KITTI / YOLO / COCO / VOC into any
of them, with a class map, KITTI's DontCare and truncation/occlusion filters) and
``robopercept labels show`` (labels drawn on their images, the check that a conversion is
right), each with metrics.json and report.html.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_bytes
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.io.labels import (
    FORMATS,
    LabelDataset,
    LabelFrame,
    assign_splits,
    draw_frame,
    parse_class_map,
    read_labels,
    write_labels,
)
from robopercept.pipelines._common import PipelineRun, run_meta, staged, write_metrics
from robopercept.viz import Report

__all__ = ["embedded_labels", "run_convert", "run_labels_show"]

_IMAGE_EXT = (".png", ".jpg", ".jpeg", ".bmp", ".webp")


def _image_of(frame: LabelFrame, folders: list[Path]) -> Path | None:
    for d in folders:
        for name in (frame.image, *(frame.stem + e for e in _IMAGE_EXT)):
            if (d / name).is_file():
                return d / name
    return None


def _image_folders(ds: LabelDataset, images: str | os.PathLike[str] | None) -> list[Path]:
    if images is not None:
        return [Path(images)]
    src = ds.source or Path(".")
    src = src.parent if src.is_file() else src
    cands = [src / "image_2", src / "training" / "image_2", src / "images", src / "JPEGImages", src]
    cands += [Path(str(src).replace("/labels", "/images"))]
    return [d for d in cands if d.is_dir()]


def _examples(
    ds: LabelDataset, folders: list[Path], limit: int, progress: Callable[[int, int], None] | None
) -> tuple[list[tuple[str, bytes]], int]:
    import cv2

    from robopercept.io.video import read_image

    out, missing = [], 0
    chosen = ds.frames if limit <= 0 else ds.frames[:limit]
    for k, f in enumerate(chosen, 1):
        p = _image_of(f, folders)
        img = read_image(p)[0] if p is not None else None
        if img is None:
            missing += 1
            continue
        ok, buf = cv2.imencode(".png", draw_frame(img, f, ds.classes))
        if ok:
            out.append((f.stem, buf.tobytes()))
        if progress:
            progress(k, len(chosen))
    return out, missing


def _summary(ds: LabelDataset) -> dict[str, float]:
    return {
        "frames": len(ds),
        "objects": int(sum(len(f.boxes) for f in ds.frames)),
        "ignore_regions": int(sum(len(f.ignore) for f in ds.frames)),
        "frames_without_size": int(sum(f.size is None for f in ds.frames)),
        "classes": len(ds.classes),
    }


def embedded_labels(out: Path, seed: int = 0, n_frames: int = 12) -> tuple[LabelDataset, Path]:
    """The embedded default labels: the simulated crossing sequence's first frames.

    Its truth boxes (class ``object``; occluded parts included, as KITTI labels full boxes),
    the images written to ``out/images``. Returns the labels and that folder.
    """
    import cv2

    from robopercept.sim.crossing import make_crossing_sequence
    from robopercept.types import Detections

    seq = make_crossing_sequence(seed=seed, n_frames=max(n_frames, 2))
    gt = seq.ground_truth()
    img_dir = out / "images"
    frames = []
    for f, img in seq.frames():
        if f > n_frames:
            break
        name = f"frame_{f:04d}.png"
        atomic_write_bytes(img_dir / name, cv2.imencode(".png", img)[1].tobytes())
        rows = gt.frame == f
        det = Detections(gt.xyxy[rows], class_id=np.zeros(int(rows.sum()), np.int64))
        frames.append(LabelFrame(name, seq.size, det))
    return LabelDataset(frames, ["object"], "embedded", img_dir), img_dir


def _read(
    source: str | os.PathLike[str] | None,
    fmt: str,
    images: str | os.PathLike[str] | None,
    out: Path,
    seed: int,
) -> tuple[LabelDataset, str | os.PathLike[str] | None]:
    if source is None:
        return embedded_labels(out, seed)
    return read_labels(source, fmt, images), images


@staged("images")
def run_convert(
    source: str | os.PathLike[str] | None = None,
    *,
    out: str | os.PathLike[str],
    seed: int = 0,
    progress: Callable[[str, int, int], None] | None = None,
    src_format: str = "kitti",
    dst_format: str = "yolo",
    images: str | os.PathLike[str] | None = None,
    classes: str | None = None,
    dontcare: str = "ignore",
    max_truncation: float | None = None,
    max_occlusion: int | None = None,
    val: float = 0.0,
    test: float = 0.0,
    examples: int = 6,
) -> PipelineRun[LabelDataset]:
    """Convert labels between KITTI, YOLO, COCO and Pascal VOC.

    Parameters
    ----------
    source : path, optional
        Labels of ``src_format``; None uses :func:`embedded_labels` (the simulated crossing
        sequence's truth boxes).
    out : path
        Run directory: the converted labels under ``labels/``, drawn examples, metrics, report.
    seed : int
        Seed of the embedded default.
    progress : callable, optional
        Unused (conversion is quick); kept for the pipeline convention.
    src_format, dst_format : {"kitti", "yolo", "coco", "voc"}
        Formats to read and to write.
    images : path, optional
        Image folder (sizes for YOLO, the drawn examples); default: beside the labels.
    classes : str, optional
        Class map ``"Car=vehicle,Misc=-"`` (``-`` drops a class) or a YAML mapping file.
    dontcare : {"ignore", "drop"}
        KITTI DontCare / COCO crowd regions kept as ignore regions (where the target format has a
        form for them) or dropped.
    max_truncation, max_occlusion : optional
        KITTI: objects more truncated / occluded become ignore regions.
    val, test : float
        Fractions of the frames put in the ``val`` and ``test`` splits (the rest ``train``),
        by a hash of each image's name and ``seed`` (YOLO only: ``labels/<split>/`` and a
        ``data.yaml`` naming each split). 0 and 0 keep the source's splits, if any.
    examples : int
        Number of frames drawn for checking.
    """
    for name, fmt in (("--from", src_format), ("--to", dst_format)):
        if fmt not in FORMATS:
            raise InvalidInputError(f"{name}: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    if dontcare not in ("ignore", "drop"):
        raise InvalidInputError(f"--dontcare: expected ignore or drop, got {dontcare!r}")
    o = Path(out)
    ds, images = _read(source, src_format, images, o, seed)
    before = _summary(ds)
    mapping = parse_class_map(classes, ds.classes)
    ds = ds.remap(mapping) if mapping else ds
    ds, filtered = ds.filter(max_truncation, max_occlusion)
    if dontcare == "drop":
        for f in ds.frames:
            f.ignore = np.zeros((0, 4))
    if val or test:
        if dst_format != "yolo":
            raise InvalidInputError(
                f"--val/--test: splits are written for --to yolo, not {dst_format}"
            )
        assign_splits(ds, val, test, seed)
    elif dst_format != "yolo":
        for f in ds.frames:
            f.split = None  # other formats have no split layout here
    splits = Counter(f.split for f in ds.frames if f.split is not None)
    files = {f"labels_{i}": p for i, p in enumerate(write_labels(ds, o / "labels", dst_format))}
    ex, missing = _examples(ds, _image_folders(ds, images), examples, None)
    for stem, png in ex:
        files[f"example_{stem}"] = atomic_write_bytes(o / "examples" / f"{stem}.png", png)
    after = _summary(ds)
    metrics: dict[str, float] = {
        **{f"source_{k}": v for k, v in before.items()},
        **after,
        "objects_filtered": filtered,
        "files_written": len([k for k in files if k.startswith("labels_")]),
        "examples_drawn": len(ex),
        "examples_without_image": missing,
        **{f"frames_{k}": int(v) for k, v in sorted(splits.items())},
    }
    meta = run_meta(
        "convert",
        source=str(source)
        if source is not None
        else f"embedded: simulated crossing sequence (seed {seed})",
        src_format=src_format,
        dst_format=dst_format,
        class_map={k: v for k, v in mapping.items()},
        dontcare=dontcare,
        max_truncation=max_truncation,
        max_occlusion=max_occlusion,
        classes=ds.classes,
        objects_per_class=ds.counts(),
        seed=seed,
    )
    files["metrics"] = write_metrics(o / "metrics.json", metrics, meta)
    report = Report("robopercept convert", meta={"from": src_format, "to": dst_format})
    s = report.section(f"{src_format} -> {dst_format}")
    s.text(
        f"{before['frames']} frame(s), {before['objects']} object(s) read; {after['objects']} written "
        f"({filtered} filtered into ignore regions), {after['ignore_regions']} ignore region(s)."
    )
    s.table([[c, n] for c, n in ds.counts().items()], ["class", "objects"])
    if mapping:
        s.table(
            [[k, v if v is not None else "(dropped)"] for k, v in mapping.items()],
            ["source class", "target"],
        )
    for stem, png in ex:
        s.figure(png, f"{stem}: converted labels drawn on the image")
    files["report"] = report.write(o / "report.html")
    return PipelineRun(o, metrics, files["report"], files, ds, report, Status.OK, None, meta)


@staged("images")
def run_labels_show(
    source: str | os.PathLike[str] | None = None,
    *,
    out: str | os.PathLike[str],
    seed: int = 0,
    progress: Callable[[str, int, int], None] | None = None,
    fmt: str = "yolo",
    images: str | os.PathLike[str] | None = None,
    limit: int = 0,
) -> PipelineRun[LabelDataset]:
    """Draw labels on their images into ``out/frames/`` (the check a conversion needs).

    Parameters
    ----------
    source : path, optional
        Labels of format ``fmt``; None draws :func:`embedded_labels`.
    out : path
        Run directory.
    seed : int
        Seed of the embedded default.
    progress : callable, optional
        ``progress(stage, done, total)`` per drawn image.
    fmt : {"kitti", "yolo", "coco", "voc"}
        Format of ``source``.
    images : path, optional
        Image folder; default: beside the labels.
    limit : int
        Draw at most this many images (0: all).
    """
    o = Path(out)
    ds, images = _read(source, fmt, images, o, seed)
    on = (lambda d, t: progress("drawing", d, t)) if progress else None
    ex, missing = _examples(ds, _image_folders(ds, images), limit, on)
    if not ex:
        raise InvalidInputError(
            f"{source}: none of the {len(ds)} labelled images was found (give --images)"
        )
    files = {
        f"frame_{stem}": atomic_write_bytes(o / "frames" / f"{stem}.png", png) for stem, png in ex
    }
    metrics = {**_summary(ds), "frames_drawn": len(ex), "frames_without_image": missing}
    meta = run_meta(
        "labels show",
        source=str(source)
        if source is not None
        else f"embedded: simulated crossing sequence (seed {seed})",
        format=fmt,
        classes=ds.classes,
        objects_per_class=ds.counts(),
        seed=seed,
    )
    files["metrics"] = write_metrics(o / "metrics.json", metrics, meta)
    report = Report("robopercept labels show", meta={"format": fmt})
    s = report.section(f"{len(ds)} labelled image(s), {metrics['objects']} object(s)")
    s.table([[c, n] for c, n in ds.counts().items()], ["class", "objects"])
    for stem, png in ex[:24]:
        s.figure(png, stem)
    files["report"] = report.write(o / "report.html")
    return PipelineRun(o, metrics, files["report"], files, ds, report, Status.OK, None, meta)
