"""Learned vision, in one run: the bundled BlazePose person detector vs OpenCV's HOG and Haar
per image (COCO photos), the instance segmenter's inference and post-processing at 640x480
(1 and 2 ONNX Runtime threads), COCO AP of our own vs pycocotools, dataset rendering rate
and training throughput. Needs the [dnn] extra; the segmenter and training rows need [train]."""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from robopercept.detect.factory import make_detector

DATA = Path(
    os.environ.get("ROBOPERCEPT_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)


def ms(fn, repeat: int = 5) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t) / repeat * 1e3


def persons() -> None:
    imgs = [
        cv2.imread(str(p))
        for p in sorted((DATA / "coco_person_subset" / "images").glob("*.jpg"))[:20]
    ]
    print("person detectors, ms per COCO photo (20 photos, 218-640 px)")
    rows = {}
    for name in ("blazepose", "blazepose-squares", "hog", "haar"):
        det = make_detector(name)
        rows[name] = ms(lambda det=det: [det(i) for i in imgs], repeat=2) / len(imgs)
    for name, v in rows.items():
        print(f"  {name:18s} {v:7.1f} ms   ({rows['hog'] / v:.1f}x HOG's speed)")


def segmenter(workdir: Path) -> None:
    try:
        import torch  # noqa: F401
    except ImportError:
        print("segmenter: needs robopercept[train] to make a model here; skipped")
        return
    from robopercept.detect.segmenter import InstanceSegmenter
    from robopercept.learn.nn.maps import instances_from_maps
    from robopercept.learn.nn.train import export_onnx
    from robopercept.learn.nn.unet import LiteUNet
    from robopercept.sim.datasets.jenga import render_jenga

    img = render_jenga(0, 0).image
    model = LiteUNet(16)
    path = workdir / "seg.onnx"
    from robopercept.learn.nn.maps import preprocess

    export_onnx(model, path, preprocess(img)[0])
    from robopercept.models import bundled_path

    print("instance segmenter (LiteUNet-16, 640x480; target <= 30 ms on 2 threads)")
    for th in (1, 2):
        seg = InstanceSegmenter(str(path), threads=th)
        t_maps = ms(lambda seg=seg: seg.maps(img), repeat=10)
        print(f"  network, {th} thread(s), float (fresh export): {t_maps:6.1f} ms")
    for name in ("jenga-blocks-fp32", "jenga-blocks"):
        s = InstanceSegmenter(str(bundled_path(name)), threads=2)
        print(
            f"  network, 2 threads, bundled {name}: {ms(lambda s=s: s.maps(img), repeat=20):6.1f} ms"
        )
    fg, bd = seg.maps(img)
    rng = np.random.default_rng(0)
    fg = (
        rng.random(fg.shape) * 0.2 + (cv2.GaussianBlur(rng.random(fg.shape), (0, 0), 6) > 0.5) * 0.8
    ).astype(np.float32)
    print(
        f"  post-processing (maps -> instances): {ms(lambda: instances_from_maps(fg, bd), 10):6.1f} ms"
    )


def coco_ap() -> None:
    from robopercept.eval.coco import evaluate_coco

    gt = json.loads((DATA / "coco_person_subset" / "instances_person_subset.json").read_text())
    rng = np.random.default_rng(0)
    res = [
        {"image_id": a["image_id"], "category_id": a["category_id"], "score": float(rng.random()),
         "bbox": list(np.asarray(a["bbox"]) + rng.normal(0, 2, 4))}
        for a in gt["annotations"]
    ]  # fmt: skip
    ours = ms(lambda: evaluate_coco(gt, res), repeat=3)
    line = f"COCO box AP on {len(gt['images'])} images / {len(res)} detections: ours {ours:.0f} ms"
    try:
        from pycocotools.coco import COCO
        from pycocotools.cocoeval import COCOeval

        def peer() -> None:
            with contextlib.redirect_stdout(io.StringIO()):
                g = COCO()
                g.dataset = copy.deepcopy(gt)
                g.createIndex()
                e = COCOeval(g, g.loadRes(copy.deepcopy(res)), "bbox")
                e.evaluate()
                e.accumulate()
                e.summarize()

        theirs = ms(peer, repeat=3)
        line += f", pycocotools {theirs:.0f} ms ({theirs / ours:.2f}x)"
    except ImportError:
        line += " (pycocotools not installed)"
    print(line)


def rendering(workdir: Path) -> None:
    from robopercept.sim.datasets.coco import write_dataset

    for workers in (1, 2):
        t = time.perf_counter()
        write_dataset(workdir / f"ds{workers}", 24, seed=workers, workers=workers)
        dt = time.perf_counter() - t
        print(
            f"dataset rendering, 640x480 Jenga, {workers} worker(s): {60 * 24 / dt:.0f} images/min"
        )


def training(workdir: Path) -> None:
    try:
        import torch
    except ImportError:
        return
    from robopercept.learn.nn.data import SegmentationData
    from robopercept.learn.nn.train import _loss
    from robopercept.learn.nn.unet import LiteUNet

    data = SegmentationData.from_coco(workdir / "ds1" / "annotations.json")
    model = LiteUNet(16)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    for crop in ((160, 128), (320, 240)):

        def step(crop=crop) -> None:
            x, y = data.batch(rng, 8, crop)
            loss = _loss(model(torch.from_numpy(x)), torch.from_numpy(y))
            opt.zero_grad()
            loss.backward()
            opt.step()

        t = ms(step, repeat=5)
        print(
            f"training, batch 8 of {crop[0]}x{crop[1]} crops: {8000 / t:.0f} crops/s ({t:.0f} ms/step)"
        )


if __name__ == "__main__":
    persons()
    coco_ap()
    with tempfile.TemporaryDirectory() as d:
        segmenter(Path(d))
        rendering(Path(d))
        training(Path(d))
