"""Write rendered samples as a COCO instances dataset with depth and per-instance truth.

Scenes: ``jenga`` (:mod:`robopercept.sim.datasets.jenga`), ``store`` and ``facade``
(:mod:`robopercept.sim.datasets.scenes`). Layout of ``out``: ``images/000000.png`` (BGR PNG),
``depth/000000.png`` (uint16 mm, 0 where nothing), ``annotations.json`` (COCO instances:
compressed-RLE visible masks, ``area`` = mask pixels, ``bbox`` from the mask, ``iscrowd`` 0;
each image also has ``camera`` (K, dist) and ``world_T_camera``; each annotation ``truth``,
per scene: a block's level, slot, push_m, painted, ``world_T_block``; a product's index, name,
position and the light level; a window's size and area (m², the drone's metric-area truth) or
a person's height). Samples render in ``workers`` processes, each from its own random stream:
the bytes depend on the seed only, not on the worker count.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.atomic import atomic_write_bytes, atomic_write_json
from robopercept.core.errors import InvalidInputError
from robopercept.io.labels.rle import polygons_from_mask, rle_encode

__all__ = ["SCENES", "annotations_of", "categories", "write_dataset"]

#: scenes ``write_dataset`` renders
SCENES = ("jenga", "store", "facade")


def categories(scene: str) -> list[dict[str, Any]]:
    """COCO categories of ``scene``."""
    from robopercept.sim.datasets.scenes import facade_categories, store_categories

    if scene == "jenga":
        return [{"id": 1, "name": "block", "supercategory": "jenga"}]
    return store_categories() if scene == "store" else facade_categories()


def annotations_of(
    sample: Any, min_area: int = 20, segmentation: str = "rle"
) -> list[dict[str, Any]]:
    """COCO annotations (without ids) of every object with >= ``min_area`` visible px.

    ``sample`` has an ``instance`` image whose id ``k + 1`` is ``sample.objects[k]``.
    ``segmentation``: ``rle`` (exact) or ``polygon`` (outlines, for tools that read only
    polygons; a part too thin for a polygon keeps the object's RLE). ``area`` and ``bbox`` are
    the mask's either way.
    """
    inst = sample.instance
    objects = sample.objects
    counts = np.bincount(inst.ravel(), minlength=len(objects) + 1)
    out = []
    for k, obj in enumerate(objects):
        if counts[k + 1] < min_area:
            continue
        m = inst == k + 1
        rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
        x0, y0 = int(cols[0]), int(rows[0])
        out.append(
            {
                "category_id": obj.category_id,
                "segmentation": (polygons_from_mask(m) or rle_encode(m))
                if segmentation == "polygon"
                else rle_encode(m),
                "area": int(counts[k + 1]),
                "bbox": [x0, y0, int(cols[-1]) - x0 + 1, int(rows[-1]) - y0 + 1],
                "iscrowd": 0,
                "truth": obj.truth,
            }
        )
    return out


def _render_one(args: tuple[str, int, int, tuple[int, int], list[str], str, int, str]) -> dict:
    scene, seed, index, size, backgrounds, out, min_area, segmentation = args
    import cv2

    from robopercept.sim.datasets.jenga import render_jenga
    from robopercept.sim.datasets.scenes import render_facade, render_store

    fn = {"jenga": render_jenga, "store": render_store, "facade": render_facade}[scene]
    s = fn(seed, index, size, [Path(p) for p in backgrounds])
    name = f"{index:06d}.png"
    ok, png = cv2.imencode(".png", s.image)
    depth = np.where(np.isfinite(s.depth), np.rint(s.depth * 1000.0), 0)
    ok2, dpng = cv2.imencode(".png", np.clip(depth, 0, 65535).astype(np.uint16))
    if not (ok and ok2):
        raise OSError(f"could not encode sample {index}")
    atomic_write_bytes(Path(out) / "images" / name, png.tobytes())
    atomic_write_bytes(Path(out) / "depth" / name, dpng.tobytes())
    w, h = size
    return {
        "image": {
            "file_name": name,
            "width": w,
            "height": h,
            "depth_file": f"depth/{name}",
            "camera": {
                "K": [round(float(v), 9) for v in s.camera.K.ravel()],
                "dist": [round(float(v), 9) for v in s.camera.dist],
            },
            "world_T_camera": [round(float(v), 9) for v in s.world_T_camera.as_matrix().ravel()],
        },
        "annotations": annotations_of(s, min_area, segmentation),
    }


def write_dataset(
    out: str | os.PathLike[str],
    n: int,
    *,
    scene: str = "jenga",
    seed: int = 0,
    workers: int = 1,
    size: tuple[int, int] = (640, 480),
    backgrounds: list[Path] | None = None,
    min_area: int = 20,
    segmentation: str = "rle",
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render ``n`` samples of ``scene`` into ``out`` and write ``annotations.json``.

    Parameters
    ----------
    out : path
        Dataset folder (created).
    n : int
        Number of images.
    scene : str
        One of :data:`SCENES`.
    seed : int
        Dataset seed (sample ``i`` depends on ``seed`` and ``i`` only).
    workers : int
        Rendering processes.
    size : (int, int)
        Image width and height in px.
    backgrounds : list of Path, optional
        Photos to use as backdrops (a random crop behind half of the images).
    min_area : int
        Objects with fewer visible px are not annotated.
    segmentation : {"rle", "polygon"}
        Mask encoding: exact RLE, or outline polygons (lossy) for polygon-only tools.
    progress : callable, optional
        ``progress(done, total)``.

    Returns
    -------
    Path
        The written ``annotations.json``.
    """
    if scene not in SCENES:
        raise InvalidInputError(f"scene: expected one of {', '.join(SCENES)}, got {scene!r}")
    if segmentation not in ("rle", "polygon"):
        raise InvalidInputError(f"segmentation: expected rle or polygon, got {segmentation!r}")
    if n < 1 or workers < 1:
        raise InvalidInputError(f"n and workers: expected >= 1, got {n} and {workers}")
    out = Path(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "depth").mkdir(parents=True, exist_ok=True)
    bg = [str(p) for p in (backgrounds or [])]
    jobs = [
        (scene, int(seed), i, tuple(size), bg, str(out), int(min_area), segmentation)
        for i in range(n)
    ]
    results: list[dict] = []
    if workers == 1:
        for i, j in enumerate(jobs):
            results.append(_render_one(j))
            if progress:
                progress(i + 1, n)
    else:
        # spawn: a forked child must not inherit the parent's OpenGL context
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            for i, r in enumerate(pool.map(_render_one, jobs, chunksize=4)):
                results.append(r)
                if progress:
                    progress(i + 1, n)
    images, anns = [], []
    for i, r in enumerate(results):
        images.append({"id": i + 1, **r["image"]})
        for a in r["annotations"]:
            anns.append({"id": len(anns) + 1, "image_id": i + 1, **a})
    return atomic_write_json(
        out / "annotations.json",
        {
            "info": {
                "description": f"robopercept synthetic {scene} dataset",
                "scene": scene,
                "seed": int(seed),
                "images": n,
            },
            "licenses": [],
            "images": images,
            "annotations": anns,
            "categories": categories(scene),
        },
    )
