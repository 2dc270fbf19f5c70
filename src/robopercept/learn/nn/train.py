"""Train :class:`~robopercept.learn.nn.unet.LiteUNet` on a COCO instance dataset, on the CPU.

AdamW with a linear warm-up and a cosine schedule over ``steps`` (or over the ``minutes`` budget when no step count
is given), loss BCE(foreground) + BCE(boundary, positive weight 3) + 0.5 Dice(boundary),
seeded (numpy crops and torch initialisation), a checkpoint after every validation (model,
optimiser, step, random states: ``resume_from`` continues from it), COCO mask AP
(a ``metric`` the caller gives: :func:`robopercept.pipelines.train.coco_mask_ap`) on the
validation set, the best model by AP kept and exported to ONNX (opset 17, any input size) checked equal to torch.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from robopercept.core.errors import InvalidInputError
from robopercept.learn.nn.data import SegmentationData, load_coco_instances
from robopercept.learn.nn.unet import LiteUNet

__all__ = ["Metric", "TrainResult", "export_onnx", "predict_instances", "train_segmenter"]

#: validation metric: per-image (masks, scores) and the COCO dict -> {"ap": ..., ...}
Metric = Callable[[list[tuple[np.ndarray, np.ndarray]], dict], dict[str, float]]


@dataclass
class TrainResult:
    """What a training run produced.

    Attributes
    ----------
    model_path : Path
        The exported ONNX of the best validation AP.
    history : list of dict
        Per validation: ``step``, ``seconds``, ``loss`` (mean since the last one), ``ap``,
        ``ap50``, ``ap75`` (mask AP on the validation set).
    best : dict
        The history entry of the exported model.
    steps : int
        Optimiser steps taken.
    onnx_max_diff : float
        Max |ONNX Runtime - torch| of the exported model's logits on a validation image.
    val_gt : dict
        The validation set's COCO dict.
    val_predictions : list
        The exported model's ``(masks (K, H, W), scores (K,))`` per validation image.
    """

    model_path: Path
    history: list[dict[str, float]] = field(default_factory=list)
    best: dict[str, float] = field(default_factory=dict)
    steps: int = 0
    onnx_max_diff: float = float("nan")
    val_gt: dict[str, Any] = field(default_factory=dict)
    val_predictions: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)


def _loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    fg = F.binary_cross_entropy_with_logits(logits[:, 0], target[:, 0])
    bd = F.binary_cross_entropy_with_logits(
        logits[:, 1], target[:, 1], pos_weight=torch.tensor(3.0)
    )
    p = torch.sigmoid(logits[:, 1])
    inter = (p * target[:, 1]).sum((1, 2))
    dice = 1 - (2 * inter + 1) / (p.sum((1, 2)) + target[:, 1].sum((1, 2)) + 1)
    return fg + bd + 0.5 * dice.mean()


def predict_instances(
    model: LiteUNet, images: list[np.ndarray], boundary_threshold: float = 0.5
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per image: instance masks ``(K, H, W)`` bool and scores ``(K,)`` (torch, eval mode)."""
    import cv2

    from robopercept.learn.nn.maps import instances_from_maps, preprocess

    out = []
    model.eval()
    with torch.no_grad():
        for img in images:
            x, (h, w) = preprocess(img)
            p = torch.sigmoid(model(torch.from_numpy(x)))[0].numpy()
            p = p[:, : (h + 1) // 2, : (w + 1) // 2]
            lab, score = instances_from_maps(p[0], p[1], boundary_threshold=boundary_threshold)
            full = cv2.resize(lab, (w, h), interpolation=cv2.INTER_NEAREST)
            masks = full[None] == np.arange(1, len(score) + 1)[:, None, None]
            out.append((masks, score))
    return out


def export_onnx(model: LiteUNet, path: str | os.PathLike[str], sample: np.ndarray) -> float:
    """Export ``model`` to ONNX and check it against torch.

    Export ``model`` to ONNX (opset 17, dynamic batch and size); returns the max
    |ONNX Runtime - torch| on ``sample`` ``(1, 3, H, W)`` (nan without onnxruntime).
    """
    from robopercept.core.atomic import atomic_write_bytes

    model.eval()
    x = torch.from_numpy(sample)
    tmp = Path(str(path) + ".tmp.onnx")
    torch.onnx.export(
        model,
        (x,),
        str(tmp),
        opset_version=17,
        dynamo=False,
        input_names=["image"],
        output_names=["maps"],
        dynamic_axes={"image": {0: "n", 2: "h", 3: "w"}, "maps": {0: "n", 2: "h2", 3: "w2"}},
    )
    atomic_write_bytes(path, tmp.read_bytes())
    tmp.unlink()
    try:
        import onnxruntime as ort
    except ImportError:
        return float("nan")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    with torch.no_grad():
        ref = model(x).numpy()
    return float(np.abs(sess.run(None, {"image": sample})[0] - ref).max())


def train_segmenter(
    train: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    metric: Metric,
    val: str | os.PathLike[str] | None = None,
    steps: int | None = None,
    minutes: float | None = None,
    seed: int = 0,
    width: int = 16,
    batch: int = 8,
    crop: tuple[int, int] = (320, 240),
    lr: float = 3e-3,
    warmup: int = 100,
    val_every: int = 100,
    threads: int | None = None,
    resume_from: str | os.PathLike[str] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> TrainResult:
    """Train a LiteUNet on the COCO dataset ``train`` and export the best model.

    Parameters
    ----------
    train, val : path
        COCO instances files (images beside them in ``images/``); without ``val`` the last
        10 % of ``train``'s images (at least one) are held out.
    out : path
        Folder for ``checkpoint.pt``, ``model.onnx``.
    metric : callable
        ``metric(predictions, gt) -> {"ap": ..., ...}`` of the validation predictions (per image
        ``(masks (K, H, W), scores (K,))``) against the validation COCO dict; the model of the
        best ``"ap"`` is kept (:func:`robopercept.pipelines.train.coco_mask_ap`: COCO mask AP).
    steps, minutes : optional
        Stop after ``steps`` optimiser steps (the cosine schedule's length, deterministic)
        and/or after ``minutes`` of wall time (the schedule then follows the clock).
    seed : int
        Seeds the crops, augmentation and initial weights.
    width, batch, crop, lr
        Network width, batch size, crop (width, height) px (multiples of 16), peak rate.
    warmup : int
        Steps of linear learning-rate warm-up. Without it one 2-minute run in four learned no
        boundaries (mask AP 0.016 at seed 1; 0.21-0.33 at the others); with 100, six runs
        (two datasets, four seeds) reached 0.26-0.37.
    val_every : int
        Steps between validations / checkpoints.
    threads : int, optional
        torch intra-op threads (default: as torch decides).
    resume_from : path, optional
        A ``checkpoint.pt`` of an earlier run to continue from (same data and options).
    progress, log : callable, optional
        ``progress("train | loss L", step, total)`` (seconds of the budget with ``minutes``
        only) and one line per validation.

    Returns
    -------
    TrainResult
    """
    if steps is None and minutes is None:
        raise InvalidInputError("train: give steps or minutes (or both)")
    if (steps is not None and steps < 1) or (minutes is not None and not minutes > 0):
        raise InvalidInputError(f"train: steps >= 1 and minutes > 0, got {steps} and {minutes}")
    if crop[0] % 16 or crop[1] % 16:
        raise InvalidInputError(f"crop: width and height must be multiples of 16, got {crop}")
    o = Path(out)
    o.mkdir(parents=True, exist_ok=True)
    if threads:
        torch.set_num_threads(int(threads))
    data = SegmentationData.from_coco(train)
    if val is not None:
        val_images, _, val_gt = load_coco_instances(val)
    else:
        import json

        gt_all = json.loads(Path(train).read_text())
        n_val = max(1, len(gt_all["images"]) // 10)
        if len(data) - n_val < 1:
            raise InvalidInputError(f"train: {len(data)} image(s) is too few to hold out a val set")
        keep = {im["id"] for im in gt_all["images"][-n_val:]}
        val_gt = {
            **gt_all,
            "images": gt_all["images"][-n_val:],
            "annotations": [a for a in gt_all["annotations"] if a["image_id"] in keep],
        }
        val_images = data.images[-n_val:]
        data = SegmentationData(data.images[:-n_val], data.fg[:-n_val], data.boundary[:-n_val])
    torch.manual_seed(seed)
    model = LiteUNet(width)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    rng = np.random.default_rng(seed)
    step, history, best, best_state = 0, [], None, None
    ck = o / "checkpoint.pt"
    if resume_from is not None:
        if not Path(resume_from).is_file():
            raise InvalidInputError(f"resume: no checkpoint at {resume_from}")
        try:
            state = torch.load(resume_from, weights_only=False)
            if int(state["width"]) != width:
                raise InvalidInputError(
                    f"resume: the checkpoint is of width {state['width']}, not {width}"
                )
        except (KeyError, RuntimeError, EOFError, OSError) as exc:
            raise InvalidInputError(f"resume: {resume_from} is not a checkpoint ({exc})") from None
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["opt"])
        step, history, best = state["step"], state["history"], state["best"]
        best_state = state["best_state"]
        rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
    total = steps if steps is not None else 10**9
    budget = minutes * 60.0 if minutes is not None else math.inf
    t0 = time.perf_counter() - (history[-1]["seconds"] if history else 0.0)
    losses: list[float] = []

    def validate() -> None:
        nonlocal best, best_state
        m = metric(predict_instances(model, val_images), val_gt)
        entry = {
            "step": step,
            "seconds": time.perf_counter() - t0,
            "loss": float(np.mean(losses)) if losses else float("nan"),
            **m,
        }
        history.append(entry)
        losses.clear()
        if best is None or entry["ap"] >= best["ap"]:
            best = entry
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
        torch.save(
            {
                "model": model.state_dict(),
                "opt": opt.state_dict(),
                "step": step,
                "history": history,
                "best": best,
                "best_state": best_state,
                "rng": rng.bit_generator.state,
                "torch_rng": torch.get_rng_state(),
                "width": width,
            },
            ck.with_name(ck.name + ".tmp"),
        )
        os.replace(ck.with_name(ck.name + ".tmp"), ck)  # a Ctrl-C mid-save keeps the last one
        if log:
            log(
                f"step {step}: loss {entry['loss']:.4f}, mask AP {entry['ap']:.3f}, "
                f"AP50 {entry['ap50']:.3f} ({entry['seconds']:.0f} s)"
            )

    while step < total:
        elapsed = time.perf_counter() - t0
        if elapsed >= budget:
            break
        frac = step / total if steps is not None else elapsed / budget
        warm = min(1.0, (step + 1) / warmup) if warmup else 1.0
        for g in opt.param_groups:
            g["lr"] = lr * warm * 0.5 * (1 + math.cos(math.pi * min(frac, 1.0)))
        model.train()
        xb, yb = data.batch(rng, batch, crop)
        loss = _loss(model(torch.from_numpy(xb)), torch.from_numpy(yb))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
        step += 1
        if progress:
            label = f"train | loss {np.mean(losses[-20:]):.3f}"
            if steps is not None:
                progress(label, step, total)
            else:
                progress(label, int(elapsed), int(budget))
        if step % val_every == 0:
            validate()
    if not history or history[-1]["step"] != step:
        validate()
    assert best is not None and best_state is not None
    model.load_state_dict(best_state)
    from robopercept.learn.nn.maps import preprocess

    sample, _ = preprocess(val_images[0])
    path = o / "model.onnx"
    diff = export_onnx(model, path, sample)
    preds = predict_instances(model, val_images)
    return TrainResult(path, history, best, step, diff, val_gt, preds)


def model_summary(model: LiteUNet) -> dict[str, Any]:
    """Parameter count and width of ``model``."""
    return {"parameters": int(sum(p.numel() for p in model.parameters())), "width": model.width}
