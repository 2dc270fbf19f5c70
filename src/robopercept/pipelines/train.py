"""``robopercept train``: an instance segmenter trained on a COCO dataset, exported to ONNX.

Writes ``model.onnx`` (the best validation mask AP), ``checkpoint.pt`` (resumable),
``model_card.json`` (recipe and measured accuracy), ``metrics.json``, a training-curve plot and
``report.html``. Needs the ``[train]`` extra (torch, CPU).
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robopercept.core.atomic import atomic_write_json
from robopercept.core.errors import InvalidInputError
from robopercept.core.extras import require
from robopercept.core.status import Status
from robopercept.pipelines._common import (
    PipelineRun,
    Progress,
    run_meta,
    staged,
    write_metrics,
)
from robopercept.viz import Report

if TYPE_CHECKING:
    from robopercept.eval.coco import CocoEvaluation

__all__ = ["coco_mask_ap", "coco_mask_evaluation", "run_train"]


def coco_mask_evaluation(predictions: list[tuple[Any, Any]], gt: dict) -> CocoEvaluation:
    """COCO mask evaluation of per-image predictions.

    ``predictions`` are ``(masks (K, H, W) bool, scores (K,))`` per image of the COCO dict
    ``gt``, in its order, all of its first category.
    """
    from robopercept.eval.coco import evaluate_coco

    cat = gt["categories"][0]["id"]
    results = [
        {"image_id": im["id"], "category_id": cat, "score": float(s), "segmentation": m}
        for im, (masks, score) in zip(gt["images"], predictions, strict=True)
        for m, s in zip(masks, score, strict=True)
    ]
    return evaluate_coco(gt, results, "segm")


def coco_mask_ap(predictions: list[tuple[Any, Any]], gt: dict) -> dict[str, float]:
    """COCO mask AP, AP50 and AP75 of per-image predictions (see :func:`coco_mask_evaluation`)."""
    e = coco_mask_evaluation(predictions, gt)
    return {"ap": e.stats["AP"], "ap50": e.stats["AP50"], "ap75": e.stats["AP75"]}


def _annotations(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / "annotations.json"
    if not p.is_file():
        raise InvalidInputError(
            f"{path}: no COCO annotations.json (a dataset from robopercept dataset)"
        )
    return p


@staged("val", "resume_from")
def run_train(
    source: str | os.PathLike[str] | None = None,
    *,
    out: str | os.PathLike[str],
    seed: int = 0,
    progress: Progress | None = None,
    val: str | os.PathLike[str] | None = None,
    minutes: float | None = None,
    steps: int | None = None,
    width: int = 16,
    batch: int = 8,
    crop: tuple[int, int] = (320, 240),
    lr: float = 3e-3,
    warmup: int = 100,
    val_every: int = 200,
    threads: int | None = None,
    resume_from: str | os.PathLike[str] | None = None,
    keep_interrupted: str | os.PathLike[str] | None = None,
    n_embedded: int = 24,
) -> PipelineRun[object]:
    """Train a LiteUNet instance segmenter.

    Parameters
    ----------
    source : path, optional
        A COCO dataset folder (or its ``annotations.json``); None renders ``n_embedded`` Jenga
        images (seed ``seed``) into ``out/data``.
    out : path
        Run directory.
    seed : int
        Training seed (and the embedded dataset's).
    progress : callable, optional
        ``progress("train", done, total)``.
    val : path, optional
        Validation dataset; default: the last 10 % of the training images.
    minutes, steps : optional
        Wall-time budget and/or optimiser steps (default: 600 steps).
    width, batch, crop, lr, warmup, val_every, threads
        Network width, batch size, crop (w, h) px, peak learning rate, warm-up steps, steps
        between validations, torch threads.
    resume_from : path, optional
        ``checkpoint.pt`` of an earlier run to continue.
    keep_interrupted : path, optional
        Where the last checkpoint goes when training is interrupted or fails (the run
        directory of an unfinished run is discarded); resume from it with ``resume_from``.
    n_embedded : int
        Images of the embedded dataset.
    """
    require("torch", "train", "robopercept train")
    from robopercept.learn.nn.train import train_segmenter

    o = Path(out)
    if source is None:
        from robopercept.sim.datasets.coco import write_dataset

        train_json = write_dataset(o / "data", n_embedded, seed=seed)
        source_name = f"embedded: {n_embedded} rendered Jenga images (seed {seed})"
    else:
        train_json = _annotations(source)
        source_name = str(source)
    val_json = _annotations(val) if val is not None else None
    if steps is None and minutes is None:
        steps = 600
    lines: list[str] = []
    try:
        res = train_segmenter(
            train_json,
            o,
            metric=coco_mask_ap,
            val=val_json,
            steps=steps,
            minutes=minutes,
            seed=seed,
            width=width,
            batch=batch,
            crop=crop,
            lr=lr,
            warmup=warmup,
            val_every=val_every,
            threads=threads,
            resume_from=resume_from,
            progress=progress,
            log=lines.append,
        )
    except BaseException:
        if keep_interrupted is not None and (o / "checkpoint.pt").is_file():
            from robopercept.core.atomic import atomic_write_bytes

            atomic_write_bytes(Path(keep_interrupted), (o / "checkpoint.pt").read_bytes())
        raise
    b = res.best
    ev = coco_mask_evaluation(res.val_predictions, res.val_gt) if res.val_predictions else None
    areas = {"small": "APs", "medium": "APm", "large": "APl"}
    metrics: dict[str, float] = {
        **({f"mask_ap_{k}": ev.stats[v] for k, v in areas.items()} if ev is not None else {}),
        **({"mask_ar100": ev.stats["AR100"]} if ev is not None else {}),
        "mask_ap": b["ap"],
        "mask_ap50": b["ap50"],
        "mask_ap75": b["ap75"],
        "best_step": b["step"],
        "steps": res.steps,
        "train_seconds": res.history[-1]["seconds"],
        "onnx_max_abs_diff": res.onnx_max_diff,
    }
    meta = run_meta(
        "train",
        source=source_name,
        val=str(val) if val is not None else "last 10 % of the training images",
        seed=seed,
        width=width,
        batch=batch,
        crop=list(crop),
        lr=lr,
        warmup=warmup,
        minutes=minutes,
        steps_asked=steps,
        history=res.history,
    )
    files = {"model": res.model_path, "checkpoint": o / "checkpoint.pt"}
    files["model_card"] = atomic_write_json(
        o / "model_card.json",
        {
            "model": "model.onnx",
            "architecture": f"LiteUNet width {width} (foreground + boundary at 1/2 resolution)",
            "input": "(N, 3, H, W) float32 RGB in [0, 1], H and W multiples of 16",
            "output": "(N, 2, H/2, W/2) logits: foreground, instance boundary",
            "recipe": {
                "command": "robopercept train",
                "train": source_name,
                "val": meta["val"],
                "seed": seed,
                "steps": res.steps,
                "batch": batch,
                "crop": list(crop),
                "lr": lr,
                "warmup": warmup,
                "torch": __import__("torch").__version__,
                "machine": platform.machine(),
            },
            "measured": {"mask_ap": b["ap"], "mask_ap50": b["ap50"], "mask_ap75": b["ap75"]},
            "onnx_max_abs_diff_vs_torch": res.onnx_max_diff,
        },
    )
    files["metrics"] = write_metrics(o / "metrics.json", metrics, meta)
    report = Report("robopercept train", meta={"source": source_name})
    s = report.section("Training")
    s.text(
        f"{res.steps} steps; best validation mask AP {b['ap']:.3f} (AP50 {b['ap50']:.3f}, AP75 "
        f"{b['ap75']:.3f}) at step {b['step']}. ONNX vs torch: max |diff| "
        f"{res.onnx_max_diff:.2g}."
    )
    s.table(
        [[h["step"], f"{h['seconds']:.0f}", f"{h['loss']:.4f}", f"{h['ap']:.3f}", f"{h['ap50']:.3f}"]
         for h in res.history],
        ["step", "s", "loss", "mask AP", "AP50"],
    )  # fmt: skip
    s.figure(_curve(res.history), "loss and validation mask AP")
    if ev is not None:
        s.figure(
            pr_figure(ev),
            f"precision-recall of the exported model on the {len(res.val_gt['images'])} "
            f"validation images (mask AP {ev.stats['AP']:.3f}, AP50 {ev.stats['AP50']:.3f}, "
            f"AP75 {ev.stats['AP75']:.3f}; small/medium/large {ev.stats['APs']:.3f} / "
            f"{ev.stats['APm']:.3f} / {ev.stats['APl']:.3f})",
        )
    files["report"] = report.write(o / "report.html")
    ok = b["ap"] > 0
    return PipelineRun(
        o, metrics, files["report"], files, res, report, Status.OK if ok else Status.FAILED,
        None, meta,
    )  # fmt: skip


def pr_figure(evaluation: CocoEvaluation) -> bytes:
    """PNG of the precision-recall curves at IoU 0.5, 0.75 and averaged over 0.5:0.95."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from robopercept.eval.coco import IOU_THRESHOLDS

    r = np.linspace(0, 1, 101)
    fig, ax = plt.subplots(figsize=(4.8, 3.6))
    for iou, style in ((0.5, "-"), (0.75, "--")):
        ax.plot(r, evaluation.pr_curve(iou), style, label=f"IoU {iou:.2f}")
    with np.errstate(all="ignore"):
        mean = np.nanmean([evaluation.pr_curve(t) for t in IOU_THRESHOLDS], axis=0)
    ax.plot(r, mean, ":", color="k", label="mean IoU 0.50:0.95")
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def _curve(history: list[dict[str, float]]) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    st = [h["step"] for h in history]
    ax.plot(st, [h["loss"] for h in history], "o-", label="training loss")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax2 = ax.twinx()
    ax2.plot(st, [h["ap"] for h in history], "s-", color="C1", label="mask AP")
    ax2.plot(st, [h["ap50"] for h in history], "^-", color="C2", label="mask AP50")
    ax2.set_ylabel("validation AP")
    fig.legend(loc="upper center", ncol=3, fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()
