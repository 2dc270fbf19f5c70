"""Product recognition in the store under its lighting levels: the course robot's vision tier.

``robopercept recognize [WORLD]`` renders training and test views from the aisles
(:func:`robopercept.sim.products.product_views`, the test views from other poses and noise),
fits every classifier on the same training pixels — HSV thresholds learnt per product colour
(the course's colour-blob detection) and, through scikit-learn, logistic regression, an RBF
SVM, k-NN and k-means colour quantisation — and detects products in the test views as blobs of
each classifier's label map. It scores each (classifier, lighting level, product class) by
precision and recall against the rendered truth (IoU >= 0.5; landmark cylinders, which share
the products' colours, products showing < 150 px and slivers < 12 px wide are ignore regions), the recall of each
individual product, and the 3-D localization of each fully visible detected product's front
face from the pinhole camera: by its mask's depth (an RGB-D camera with 1 % depth noise) and,
without depth, by the rays of its bottom edge to the floor.

Outputs: ``metrics.json``, ``classes.csv`` (per classifier, level and class), ``products.csv``
(recall per product), ``localization.csv`` (per located product), ``f1.png``, ``examples.png``
and ``report.html``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.atomic import atomic_write_bytes, atomic_write_text
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.detect.products import ProductDetector
from robopercept.eval.detection import ClassCounts, class_counts
from robopercept.learn.pixel_classifier import PixelClassifier, labelled_pixels
from robopercept.pipelines._common import PipelineRun, Progress, run_meta, staged, write_metrics
from robopercept.sim.products import (
    LIGHTING_LEVELS,
    ProductView,
    front_face_centre_truth,
    front_normal,
    product_boxes,
    product_classes,
    product_names,
    product_views,
)
from robopercept.vision.color import HsvClassifier
from robopercept.vision.locate import floor_contact_points, front_face_centre, mask_points
from robopercept.viz import Report, new_figure, save_figure

__all__ = [
    "CLASSIFIERS",
    "RecognitionResult",
    "evaluate_recognition",
    "make_classifier",
    "run_recognition",
]

#: ``--classifiers`` choices: HSV thresholds and the scikit-learn pixel classifiers
CLASSIFIERS = ("hsv", "logreg", "svm", "knn", "kmeans")
_DEPTH_NOISE = 0.01  # relative depth noise of the simulated RGB-D camera


def make_classifier(name: str, seed: int = 0) -> Any:
    """An unfitted classifier by name (one of :data:`CLASSIFIERS`)."""
    if name == "hsv":
        return HsvClassifier()
    if name not in CLASSIFIERS:
        raise InvalidInputError(
            f"classifier: expected one of {', '.join(CLASSIFIERS)}, got {name!r}"
        )
    return PixelClassifier(name, seed=seed)


@dataclass
class RecognitionResult:
    """Scores of every classifier.

    ``counts[(name, level)]`` per class, ``product_recall[name]`` ``(levels, products)``,
    localization errors (m) of the first ML classifier's fully visible detections by depth and
    by floor rays, fit seconds and per-image predict ms.
    """

    classes: list[str]
    products: list[str]
    levels: list[float]
    classifiers: list[str]
    counts: dict[tuple[str, float], ClassCounts] = field(default_factory=dict)
    product_recall: dict[str, np.ndarray] = field(default_factory=dict)
    located: list[dict[str, Any]] = field(default_factory=list)
    fit_s: dict[str, float] = field(default_factory=dict)
    predict_ms: dict[str, float] = field(default_factory=dict)
    fitted: dict[str, Any] = field(default_factory=dict)

    def errors(self, method: str) -> np.ndarray:
        """Horizontal localization errors (m) by ``method`` (``"depth"`` or ``"floor"``)."""
        return np.array([r[f"{method}_error_m"] for r in self.located], float)


def evaluate_recognition(
    world: Any,
    train: Sequence[ProductView],
    test: Sequence[ProductView],
    classifiers: Sequence[str] = CLASSIFIERS,
    *,
    seed: int = 0,
    min_area: int = 150,
    progress: Progress | None = None,
) -> RecognitionResult:
    """Fit each classifier on ``train``'s pixels and score it on ``test`` (see module doc)."""
    classes = product_classes(world)
    names = product_names(world)
    boxes = product_boxes(world)
    levels = sorted({v.lighting for v in test}, reverse=True)
    res = RecognitionResult(classes, names, levels, list(classifiers))
    x, y = labelled_pixels(
        [v.image for v in train],
        [v.class_map(world, classes) for v in train],
        [v.ignore for v in train],
        seed=seed,
    )
    truths = [v.truth(world, classes, min_area) for v in test]
    locator = next((c for c in classifiers if c != "hsv"), classifiers[0])
    rng = np.random.default_rng(seed + 7)
    for k, name in enumerate(classifiers):
        if progress:
            progress("classifiers", k, len(classifiers))
        clf = make_classifier(name, seed)
        t0 = time.perf_counter()
        clf.fit(x, y)
        res.fit_s[name] = time.perf_counter() - t0
        res.fitted[name] = clf
        det = ProductDetector(clf, classes, min_area=min_area)
        t0 = time.perf_counter()
        dets = [det(v.image) for v in test]
        res.predict_ms[name] = 1000 * (time.perf_counter() - t0) / len(test)
        recall = np.zeros((len(levels), len(names)))
        for li, lv in enumerate(levels):
            idx = [i for i, v in enumerate(test) if v.lighting == lv]
            cc = class_counts(
                (
                    (dets[i].xyxy, dets[i].score, dets[i].class_id, t.xyxy, t.class_id, t.ignore)
                    for i, t in ((i, truths[i]) for i in idx)
                ),
                len(classes),
            )
            res.counts[(name, lv)] = cc
            seen = np.zeros(len(names))
            hit = np.zeros(len(names))
            for i, m in zip(idx, cc.matched, strict=True):
                t = truths[i]
                ok = (t.product >= 0) & ~t.ignore
                np.add.at(seen, t.product[ok], 1)
                np.add.at(hit, t.product[ok & m], 1)
            recall[li] = np.where(seen > 0, hit / np.maximum(seen, 1), np.nan)
        res.product_recall[name] = recall
        if name == locator:
            _locate(world, boxes, names, test, truths, dets, rng, res)
    if progress:
        progress("classifiers", len(classifiers), len(classifiers))
    return res


def _locate(world, boxes, names, test, truths, dets, rng, res) -> None:
    """Front-face localization of every detection matched to a fully visible product."""
    from robopercept.types.boxes import box_iou

    for v, t, d in zip(test, truths, dets, strict=True):
        full = np.flatnonzero(t.inside & ~t.ignore & (t.product >= 0))
        if not len(full) or not len(d):
            continue
        iou = box_iou(d.xyxy, t.xyxy[full])
        for j, g in enumerate(full):
            i = int(np.argmax(iou[:, j]))
            if iou[i, j] < 0.5 or d.class_id[i] != t.class_id[g]:
                continue
            box = boxes[t.product[g]]
            normal = front_normal(world, box)
            truth_xy = front_face_centre_truth(world, box)
            noisy = v.depth * (1.0 + _DEPTH_NOISE * rng.standard_normal(v.depth.shape))
            est_d, n_d = front_face_centre(
                mask_points(d.mask[i], noisy, v.camera, v.world_T_camera), normal
            )
            est_f, n_f = front_face_centre(
                floor_contact_points(d.mask[i], v.camera, v.world_T_camera), normal
            )
            res.located.append(
                {
                    "product": names[t.product[g]],
                    "lighting": v.lighting,
                    "range_m": float(np.linalg.norm(truth_xy - v.world_T_camera.translation[:2])),
                    "depth_error_m": float(np.linalg.norm(est_d - truth_xy)),
                    "floor_error_m": float(np.linalg.norm(est_f - truth_xy)),
                    "depth_points": n_d,
                    "floor_points": n_f,
                }
            )


def _level_key(lv: float) -> str:
    return f"light{round(lv * 100):d}"


@staged()
def run_recognition(
    source: str | Path | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    train: int = 20,
    test: int = 40,
    classifiers: Sequence[str] | str = CLASSIFIERS,
    lighting: Sequence[float] = LIGHTING_LEVELS,
) -> PipelineRun[RecognitionResult]:
    """Train and score the product classifiers on rendered store views.

    Parameters
    ----------
    source : path, optional
        A world YAML with ``kind: product`` boxes between shelves; None: the packaged ``store``.
    train, test : int
        Views per lighting level to train on and to test on (test views use other poses).
    classifiers : list of str or comma-separated str
        Any of :data:`CLASSIFIERS`.
    lighting : list of float
        Multipliers of the world's lights.
    """
    from robopercept.sim.world import load_scenario, load_world

    names = (
        [s.strip() for s in classifiers.split(",") if s.strip()]
        if isinstance(classifiers, str)
        else list(classifiers)
    )
    bad = [c for c in names if c not in CLASSIFIERS]
    if bad or not names:
        raise InvalidInputError(
            f"classifiers: unknown {bad or 'empty list'}; expected some of {', '.join(CLASSIFIERS)}"
        )
    for nm, n in (("train", train), ("test", test)):
        if int(n) < 1:
            raise InvalidInputError(f"{nm}: expected >= 1 view per lighting level, got {n}")
    world = load_scenario("store") if source is None else load_world(source)
    if not product_boxes(world):
        raise InvalidInputError(f"world {world.name!r} has no 'kind: product' boxes to recognise")
    out = Path(out)
    t0 = time.perf_counter()
    if progress:
        progress("render", 0, 2)
    train_views = product_views(
        world, int(train), lighting=lighting, seed=seed * 2 + 1, min_product_px=300
    )
    if progress:
        progress("render", 1, 2)
    test_views = product_views(
        world, int(test), lighting=lighting, seed=seed * 2 + 2, min_product_px=300
    )
    if progress:
        progress("render", 2, 2)
    res = evaluate_recognition(world, train_views, test_views, names, seed=seed, progress=progress)
    return _write(
        out, res, world, test_views, seed, int(train), int(test), time.perf_counter() - t0
    )


def _write(out, res: RecognitionResult, world, test_views, seed, n_train, n_test, seconds):
    metrics: dict[str, float] = {"views_train": n_train, "views_test": n_test}
    rows = ["classifier,lighting,class,tp,fp,n_gt,precision,recall,f1"]
    for (name, lv), cc in res.counts.items():
        key = f"{name}_{_level_key(lv)}"
        metrics[f"{key}_precision_min"] = float(np.nanmin(cc.precision))
        metrics[f"{key}_recall_min"] = float(np.nanmin(cc.recall))
        metrics[f"{key}_f1_mean"] = float(np.nanmean(cc.f1))
        for c, cname in enumerate(res.classes):
            rows.append(
                f"{name},{lv:g},{cname},{cc.tp[c]},{cc.fp[c]},{cc.n_gt[c]},"
                f"{cc.precision[c]:.4f},{cc.recall[c]:.4f},{cc.f1[c]:.4f}"
            )
    for name in res.classifiers:
        metrics[f"{name}_fit_s"] = res.fit_s[name]
        metrics[f"{name}_predict_ms"] = res.predict_ms[name]
        metrics[f"{name}_product_recall_min"] = float(np.nanmin(res.product_recall[name]))
    for method in ("depth", "floor"):
        e = res.errors(method)
        metrics[f"located_{method}_median_m"] = float(np.median(e)) if len(e) else float("nan")
        metrics[f"located_{method}_p90_m"] = float(np.percentile(e, 90)) if len(e) else float("nan")
    metrics["located_count"] = len(res.located)
    metrics["seconds"] = seconds
    meta = run_meta(
        "recognize",
        world=world.name,
        seed=seed,
        classes=res.classes,
        lighting=res.levels,
        classifiers=res.classifiers,
        truth="rendered instance images; IoU >= 0.5; landmarks, < 150 px products and < 12 px slivers ignored",
        depth_noise=_DEPTH_NOISE,
    )
    files = {"metrics": write_metrics(out / "metrics.json", metrics, meta)}
    files["classes"] = atomic_write_text(out / "classes.csv", "\n".join(rows) + "\n")
    prow = ["classifier,lighting," + ",".join(res.products)]
    for name in res.classifiers:
        for li, lv in enumerate(res.levels):
            r = res.product_recall[name][li]
            prow.append(f"{name},{lv:g}," + ",".join("" if np.isnan(v) else f"{v:.4f}" for v in r))
    files["products"] = atomic_write_text(out / "products.csv", "\n".join(prow) + "\n")
    keys = [
        "product",
        "lighting",
        "range_m",
        "depth_error_m",
        "floor_error_m",
        "depth_points",
        "floor_points",
    ]
    lrow = [",".join(keys)] + [
        ",".join(f"{r[k]:.4f}" if isinstance(r[k], float) else str(r[k]) for k in keys)
        for r in res.located
    ]
    files["localization"] = atomic_write_text(out / "localization.csv", "\n".join(lrow) + "\n")
    figs = {"f1.png": _f1_figure(res), "examples.png": _examples(res, world, test_views)}
    for fname, png in figs.items():
        files[fname] = atomic_write_bytes(out / fname, png)
    report = Report(
        "robopercept recognize", meta={"world": world.name, "version": meta["robopercept_version"]}
    )
    darkest = res.levels[-1]
    s = report.section(
        f"Product recognition in the {world.name} under {len(res.levels)} lighting levels"
    )
    best = max(res.classifiers, key=lambda c: float(np.nanmean(res.counts[(c, darkest)].f1)))
    ok = all(
        np.nanmin(res.counts[(best, lv)].precision) >= 0.95
        and np.nanmin(res.counts[(best, lv)].recall) >= 0.95
        for lv in res.levels
    )
    s.status(
        ok,
        f"best under the darkest light ({darkest:g}): {best}, mean F1 "
        f"{np.nanmean(res.counts[(best, darkest)].f1):.3f}; every class P, R >= 0.95 at every level: {ok}",
    )
    s.table(
        [
            [
                name,
                f"{lv:g}",
                f"{np.nanmin(cc.precision):.3f}",
                f"{np.nanmin(cc.recall):.3f}",
                f"{np.nanmean(cc.f1):.3f}",
            ]
            for (name, lv), cc in res.counts.items()
        ],
        ["classifier", "lighting", "min precision", "min recall", "mean F1"],
    )
    for fname, png in figs.items():
        s.figure(png, fname.removesuffix(".png"))
    s.table(metrics)
    files["report"] = report.write(out / "report.html")
    return PipelineRun(
        out,
        metrics,
        files["report"],
        files,
        res,
        report,
        status=Status.OK if ok else Status.QUESTIONABLE,
        meta=meta,
    )


def _f1_figure(res: RecognitionResult) -> bytes:
    fig, ax = new_figure(size=(6.4, 3.6))
    for name in res.classifiers:
        ax.plot(
            res.levels,
            [np.nanmean(res.counts[(name, lv)].f1) for lv in res.levels],
            "o-",
            label=name,
        )
    ax.set_xlabel("lighting multiplier")
    ax.set_ylabel("mean F1 over product classes")
    ax.invert_xaxis()
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return save_figure(fig)


def _examples(res: RecognitionResult, world, test_views) -> bytes:
    """The first test view at each lighting level with the first ML classifier's detections.

    The view is shown as rendered; the boxes are drawn in white.
    """
    import cv2

    name = next((c for c in res.classifiers if c != "hsv"), res.classifiers[0])
    det = ProductDetector(res.fitted[name], res.classes)
    views = [next(v for v in test_views if v.lighting == lv) for lv in res.levels]
    fig, axes = new_figure(1, len(views), size=(3.2 * len(views), 2.8))
    for ax, v in zip(np.atleast_1d(axes), views, strict=True):
        img = v.image.copy()
        d = det(img)
        for b, cn in zip(d.xyxy.astype(int), d.data["class_name"], strict=True):
            cv2.rectangle(img, tuple(b[:2]), tuple(b[2:] - 1), (255, 255, 255), 1)
            cv2.putText(
                img, str(cn), (int(b[0]), max(int(b[1]) - 2, 8)), 0, 0.35, (255, 255, 255), 1
            )
        ax.imshow(img[..., ::-1])
        ax.set_title(f"lighting {v.lighting:g}", fontsize=9)
        ax.axis("off")
    return save_figure(fig)
