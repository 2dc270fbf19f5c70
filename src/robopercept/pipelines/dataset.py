"""``robopercept dataset``: rendered instance-segmentation datasets in COCO format.

Writes ``images/``, ``depth/``, ``annotations.json`` (:mod:`robopercept.sim.datasets.coco`),
drawn examples, ``metrics.json`` (images, instances, instances per image and per category, area
percentiles, background photos used / unreadable, images per minute) and ``report.html``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_bytes
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.pipelines._common import (
    PipelineRun,
    Progress,
    run_meta,
    stage_progress,
    staged,
    write_metrics,
)
from robopercept.viz import Report

__all__ = ["run_dataset"]

_PHOTO_EXT = (".jpg", ".jpeg", ".png")


def _overlay(image: np.ndarray, masks: list[np.ndarray]) -> bytes:
    """PNG of ``image`` with each mask's outline in its own colour."""
    import cv2

    vis = image.copy()
    rng = np.random.default_rng(0)
    for m in masks:
        c = tuple(int(v) for v in rng.integers(60, 256, 3))
        cnts, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(vis, cnts, -1, c, 1)
    _, png = cv2.imencode(".png", vis)
    return png.tobytes()


def _readable(photos: list[Path]) -> tuple[list[Path], list[Path]]:
    """Split ``photos`` into those OpenCV decodes and those it cannot (read at 1/8 size)."""
    import cv2

    ok, bad = [], []
    for p in photos:
        (ok if cv2.imread(str(p), cv2.IMREAD_REDUCED_GRAYSCALE_8) is not None else bad).append(p)
    return ok, bad


@staged("backgrounds")
def run_dataset(
    source: str | None = None,
    *,
    out: str | os.PathLike[str],
    seed: int = 0,
    progress: Progress | None = None,
    n: int = 50,
    workers: int = 1,
    size: tuple[int, int] = (640, 480),
    backgrounds: str | os.PathLike[str] | None = None,
    min_area: int = 20,
    segmentation: str = "rle",
    examples: int = 4,
) -> PipelineRun[Path]:
    """Render a synthetic COCO instance-segmentation dataset.

    Parameters
    ----------
    source : str, optional
        The scene (:data:`robopercept.sim.datasets.coco.SCENES`: ``jenga``, ``store``,
        ``facade``; default ``jenga``).
    out : path
        Dataset and run directory.
    seed : int
        Dataset seed: the same seed gives the same bytes, whatever ``workers``.
    progress : callable, optional
        ``progress("render", done, total)``.
    n : int
        Images.
    workers : int
        Rendering processes.
    size : (int, int)
        Width and height in px.
    backgrounds : path, optional
        A folder of photos used as backdrops behind half of the images (Jenga) or as the sky
        (facade). Photos OpenCV cannot decode are left out and counted
        (``backgrounds_unreadable``, named in the report); none readable is an error.
    min_area : int
        Instances with fewer visible px are not annotated.
    segmentation : {"rle", "polygon"}
        Mask encoding in ``annotations.json``: exact RLE or outline polygons.
    examples : int
        Images drawn with their masks in the report.
    """
    from robopercept.io.labels.rle import segmentation_mask
    from robopercept.sim.datasets.coco import write_dataset

    scene = source or "jenga"
    photos: list[Path] = []
    unreadable: list[Path] = []
    if backgrounds is not None:
        b = Path(backgrounds)
        if not b.is_dir():
            raise InvalidInputError(f"--backgrounds {b}: not a folder")
        photos = sorted(p for p in b.iterdir() if p.suffix.lower() in _PHOTO_EXT)
        if not photos:
            raise InvalidInputError(f"--backgrounds {b}: no .jpg or .png photos in it")
        photos, unreadable = _readable(photos)
        if not photos:
            raise InvalidInputError(
                f"--backgrounds {b}: none of its {len(unreadable)} photos can be read "
                f"(first: {unreadable[0].name})"
            )
    o = Path(out)
    t0 = time.perf_counter()
    ann_path = write_dataset(
        o,
        n,
        scene=scene,
        seed=seed,
        workers=workers,
        size=size,
        backgrounds=photos,
        min_area=min_area,
        segmentation=segmentation,
        progress=stage_progress(progress, "render"),
    )
    elapsed = time.perf_counter() - t0
    data = json.loads(ann_path.read_text())
    per_image = np.bincount([a["image_id"] for a in data["annotations"]], minlength=n + 1)[1:]
    areas = np.array([a["area"] for a in data["annotations"]], float)
    cats = {c["id"]: c["name"] for c in data["categories"]}
    per_cat = np.bincount([a["category_id"] for a in data["annotations"]], minlength=len(cats) + 1)
    metrics: dict[str, float] = {
        "images": n,
        "instances": len(areas),
        "instances_per_image_mean": float(per_image.mean()),
        "instances_per_image_min": int(per_image.min()),
        "area_px_p10": float(np.percentile(areas, 10)) if areas.size else 0.0,
        "area_px_median": float(np.median(areas)) if areas.size else 0.0,
        **{f"instances_{name}": int(per_cat[i]) for i, name in cats.items()},
        "backgrounds_used": len(photos),
        "backgrounds_unreadable": len(unreadable),
        "images_per_minute": 60.0 * n / max(elapsed, 1e-9),
    }
    if scene == "jenga" and areas.size:
        truth = [a["truth"] for a in data["annotations"]]
        metrics["painted_fraction"] = float(np.mean([t["painted"] for t in truth]))
        metrics["pushed_instances"] = int(sum(t["push_m"] != 0 for t in truth))
    meta = run_meta(
        "dataset",
        scene=scene,
        seed=seed,
        workers=workers,
        size=list(size),
        backgrounds=str(backgrounds) if backgrounds is not None else None,
        min_area=min_area,
        segmentation=segmentation,
    )
    files = {"annotations": ann_path}
    files["metrics"] = write_metrics(o / "metrics.json", metrics, meta)
    report = Report(f"robopercept dataset {scene}", meta={"seed": seed, "images": n})
    s = report.section("Dataset")
    s.text(
        f"{n} images, {len(areas)} annotated instances ({metrics['instances_per_image_mean']:.1f} "
        f"per image), rendered at {metrics['images_per_minute']:.0f} images/min with "
        f"{workers} worker(s). COCO instances JSON: annotations.json (RLE masks, area = mask "
        "area); depth in depth/ (uint16 mm)."
    )
    if unreadable:
        s.text(
            f"{len(unreadable)} of the {len(photos) + len(unreadable)} background photos could "
            f"not be read and were not used: {', '.join(p.name for p in unreadable[:10])}"
            + (" ..." if len(unreadable) > 10 else "")
        )
    s.table([[name, int(per_cat[i])] for i, name in cats.items()], ["category", "instances"])
    import cv2

    for im in data["images"][: max(0, examples)]:
        img = cv2.imread(str(o / "images" / im["file_name"]))
        masks = [
            segmentation_mask(a["segmentation"], im["height"], im["width"])
            for a in data["annotations"]
            if a["image_id"] == im["id"]
        ]
        png = _overlay(img, masks)
        files[f"example_{im['id']}"] = atomic_write_bytes(o / "examples" / im["file_name"], png)
        s.figure(png, f"{im['file_name']}: {len(masks)} annotated instance masks")
    files["report"] = report.write(o / "report.html")
    return PipelineRun(o, metrics, files["report"], files, ann_path, report, Status.OK, None, meta)
