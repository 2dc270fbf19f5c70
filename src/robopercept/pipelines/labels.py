"""Label conversion and inspection.

``robopercept convert`` (KITTI / YOLO / COCO / VOC into any
of them, with a class map, KITTI's DontCare and truncation/occlusion filters) and
``robopercept labels show`` (labels drawn on their images, the check that a conversion is
right), each with metrics.json and report.html.
"""

from __future__ import annotations

import os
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
    draw_frame,
    parse_class_map,
    read_labels,
    write_labels,
)
from robopercept.pipelines._common import PipelineRun, run_meta, staged, write_metrics
from robopercept.viz import Report

__all__ = ["run_convert", "run_labels_show"]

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


@staged("images")
def run_convert(
    source: str | os.PathLike[str],
    *,
    out: str | os.PathLike[str],
    src_format: str,
    dst_format: str,
    images: str | os.PathLike[str] | None = None,
    classes: str | None = None,
    dontcare: str = "ignore",
    max_truncation: float | None = None,
    max_occlusion: int | None = None,
    examples: int = 6,
    seed: int = 0,
    progress: Callable[[str, int, int], None] | None = None,
) -> PipelineRun[LabelDataset]:
    """Convert labels ``source`` of ``src_format`` to ``dst_format`` under ``out``.

    ``classes`` renames or drops classes (``"Car=vehicle,Misc=-"`` or a YAML mapping);
    ``dontcare`` keeps KITTI DontCare / COCO crowd regions as ignore regions (``ignore``, where
    the target has a form for them) or drops them (``drop``); objects more truncated or occluded
    than the limits become ignore regions.
    """
    for name, fmt in (("--from", src_format), ("--to", dst_format)):
        if fmt not in FORMATS:
            raise InvalidInputError(f"{name}: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    if dontcare not in ("ignore", "drop"):
        raise InvalidInputError(f"--dontcare: expected ignore or drop, got {dontcare!r}")
    o = Path(out)
    ds = read_labels(source, src_format, images)
    before = _summary(ds)
    mapping = parse_class_map(classes, ds.classes)
    ds = ds.remap(mapping) if mapping else ds
    ds, filtered = ds.filter(max_truncation, max_occlusion)
    if dontcare == "drop":
        for f in ds.frames:
            f.ignore = np.zeros((0, 4))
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
    }
    meta = run_meta(
        "convert",
        source=str(source),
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
    source: str | os.PathLike[str],
    *,
    out: str | os.PathLike[str],
    fmt: str,
    images: str | os.PathLike[str] | None = None,
    limit: int = 0,
    seed: int = 0,
    progress: Callable[[str, int, int], None] | None = None,
) -> PipelineRun[LabelDataset]:
    """Draw the labels of ``source`` (format ``fmt``) on their images into ``out/frames/``."""
    o = Path(out)
    ds = read_labels(source, fmt, images)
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
        source=str(source),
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
