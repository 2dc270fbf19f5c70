"""Range-from-image pipeline: train GP range models on panoramas with true ranges, predict full
scans with per-beam uncertainty on other panoramas, evaluate, and build reflection maps from the
predictions beside the map from the true ranges."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_npz
from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.eval.maps import compare_maps
from robopercept.geometry import SE2
from robopercept.io.video import read_image
from robopercept.mapping import integrate_beams
from robopercept.pipelines._common import PipelineRun, Progress, run_meta, staged, write_metrics
from robopercept.ranging.features import edge_features
from robopercept.ranging.model import RangeModel, SingleFeatureBaseline
from robopercept.sim.range_dataset import RangeDataset, make_range_dataset, vary_world
from robopercept.types import GridMap, RangeScan
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["RangingResult", "load_range_dataset", "run_ranging"]


@dataclass
class RangingResult:
    """The best configuration's predicted scans on the test images and the two reflection maps
    (from the predictions, from the true ranges)."""

    best: str
    scans: list[RangeScan]
    map_predicted: GridMap
    map_true: GridMap


def load_range_dataset(
    run_dir: str | Path,
    image_topic: str | None = None,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    omni: bool = False,
) -> RangeDataset:
    """Panoramas, true ranges and poses of a run written by ``robopercept sim``, or of a ROS
    bag's panoramas (``omni``: raw donut images, unwarped), laser scans and odometry (the
    topics; :func:`~robopercept.io.datasets.rosbag_range.range_data_from_bag`)."""
    import cv2

    from robopercept.io.datasets.simulated import load_simulated
    from robopercept.io.rosbag import is_bag
    from robopercept.sim.world import World

    if is_bag(run_dir):
        from robopercept.io.datasets.rosbag_range import range_data_from_bag

        b = range_data_from_bag(
            run_dir,
            image_topic=image_topic,
            scan_topic=scan_topic,
            odom_topic=odom_topic,
            omni=omni,
        )
        return RangeDataset(World(Path(run_dir).name), b.poses, b.panoramas, b.ranges, b.bearing)
    if image_topic is not None:
        raise InvalidInputError(f"topic {image_topic!r}: {run_dir} is not a ROS bag")

    run = load_simulated(run_dir)
    paths = run.images("panorama")
    if not paths or len(paths) != len(run.panorama_stamps):
        raise InvalidInputError(
            f"{run_dir}: expected panorama images matching panoramas.npz (run robopercept sim with --image-every > 0)"
        )
    poses = run.truth.interpolate(run.panorama_stamps).poses
    panoramas = []
    for p in paths:  # every panorama readable and of one size (reliability D27, D29)
        img, why = read_image(p)
        if img is None:
            raise DatasetFormatError(f"panorama image: {why}", p)
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        if panoramas and img.shape != panoramas[0].shape:
            raise DatasetFormatError(
                f"panorama is {img.shape[1]}x{img.shape[0]} px, the run's others {panoramas[0].shape[1]}x{panoramas[0].shape[0]}",
                p,
            )
        panoramas.append(img)
    return RangeDataset(
        World(str(run.meta.get("scenario", "run"))),
        poses,
        panoramas,
        run.panorama_true_range,
        run.panorama_bearing,
    )


def _evaluate(
    model: RangeModel, data: RangeDataset, max_range: float, smooth: bool
) -> tuple[dict[str, float], list[RangeScan]]:
    scans = [model.predict(p, data.bearing, smooth=smooth) for p in data.panoramas]
    mu = np.concatenate([s.range for s in scans])
    sd = np.sqrt(np.concatenate([s.range_var for s in scans]))
    y = np.minimum(data.ranges.ravel(), max_range)
    ok = np.isfinite(y)
    e = mu[ok] - y[ok]
    return {
        "rmse_m": float(np.sqrt(np.mean(e**2))),
        "mae_m": float(np.mean(np.abs(e))),
        "mean_rel_err": float(np.mean(np.abs(e) / np.maximum(y[ok], 0.1))),
        "coverage68": float(np.mean(np.abs(e) <= sd[ok])),
        "coverage95": float(np.mean(np.abs(e) <= 1.96 * sd[ok])),
    }, scans


@staged("train_run")
def run_ranging(
    source: str | Path | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    train_run: str | Path | None = None,
    features: tuple[str, ...] = ("feature", "pca", "lda"),
    gbp: bool = True,
    n_train: int = 24,
    n_test: int = 16,
    train_variants: int = 3,
    max_train: int | None = None,
    max_range: float = 10.0,
    image_topic: str | None = None,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    omni: bool = False,
) -> PipelineRun[RangingResult]:
    """Train GP range models on panoramas with true ranges and predict scans on other ones.

    Parameters
    ----------
    source : path, optional
        The test run (a ``robopercept sim`` output or a ROS bag with panoramas, laser scans and
        odometry); None means the simulated office with moved furniture and other lighting
        (``n_test`` images).
    out : path
        Run directory (``predicted_scans.npz``, ``metrics.json``, plots, ``report.html``).
    seed : int
        Seed of the default runs and of the models' subsampling.
    progress : callable, optional
        ``progress(stage, done, total)``, once per trained feature set.
    train_run : path, optional
        Training run; None means ``n_train`` random poses in the simulated office plus
        ``n_train // 3`` in each of ``train_variants`` variants of it (other furniture
        positions and lighting, none the test's): the held-out variants calibrate the
        predictive variance for a changed scene.
    features, gbp, max_train, max_range
        Configurations (``feature``, ``pca``, ``lda``; each also with GP smoothing over bearing
        when ``gbp``), columns training each first GP (default 1500 for the 4-D Feature-GP,
        600 for PCA/LDA) and the range cap in m.
    image_topic, scan_topic, odom_topic : str
        Topics of a bag ``source`` / ``train_run`` (image topic None: the bag's only one).
    omni : bool
        A bag's images are raw omnidirectional (donut) images, unwarped to panoramas.
    """
    out = Path(out)
    test_run = source
    known = ("feature", "pca", "lda")
    if not features or any(f not in known for f in features):
        raise InvalidInputError(
            f"features: expected one or more of {', '.join(known)}, got {', '.join(features) or 'none'}"
        )
    from robopercept.sim.world import load_scenario

    topics = (image_topic, scan_topic, odom_topic, omni)
    office = load_scenario("office")
    if train_run:
        train, groups = load_range_dataset(train_run, *topics), None
    else:
        parts = [make_range_dataset(office, n_train, seed=seed)]
        parts += [
            make_range_dataset(
                vary_world(office, seed=1000 + 10 * seed + k),
                max(1, n_train // 3),
                seed=2000 + 10 * seed + k,
            )
            for k in range(train_variants)
        ]
        # the office is always trained on; each variant is held out in turn, as the test is
        groups = np.concatenate([np.full(len(d.panoramas), k - 1) for k, d in enumerate(parts)])
        train = RangeDataset(
            office,
            np.concatenate([d.poses for d in parts]),
            [p for d in parts for p in d.panoramas],
            np.concatenate([d.ranges for d in parts]),
            parts[0].bearing,
        )
    test = (
        load_range_dataset(test_run, *topics)
        if test_run
        else make_range_dataset(vary_world(office, seed=seed + 1), n_test, seed=seed + 5)
    )
    ytr = np.minimum(train.ranges, max_range)
    metrics: dict[str, float] = {}
    rows = []
    ftr = np.concatenate([edge_features(p) for p in train.panoramas])
    fte = np.concatenate([edge_features(p) for p in test.panoramas])
    yte = np.minimum(test.ranges.ravel(), max_range)
    for k, name in enumerate(("boundary-row", "sobel-row", "canny-row")):
        b = SingleFeatureBaseline(k).fit(ftr, ytr.ravel())
        e = b.predict(fte) - yte
        ok = np.isfinite(e)
        rmse = float(np.sqrt(np.mean(e[ok] ** 2)))
        metrics[f"baseline_{name}_rmse_m"] = rmse
        rows.append(
            [f"baseline: {name}", rmse, float(np.mean(np.abs(e[ok]))), float("nan"), float("nan")]
        )
    best_scans: list[RangeScan] = []
    best = np.inf
    models = {}
    for i, f in enumerate(features):  # one first GP per feature set, evaluated with/without GBP
        n = max_train or (1500 if f == "feature" else 600)  # low-dimensional inputs: more pay
        models[f] = RangeModel(f, gbp=gbp, max_train=n, max_range=max_range, seed=seed).fit(
            train.panoramas, ytr, groups=groups
        )
        if progress:
            progress("training", i + 1, len(features))
    for f, g in [(f, False) for f in features] + ([(f, True) for f in features] if gbp else []):
        model = models[f]
        m, scans = _evaluate(model, test, max_range, smooth=g)
        name = f"{f.upper() if f != 'feature' else 'Feature'}-GP" + ("+GBP" if g else "")
        for k, v in m.items():
            metrics[f"{name.lower().replace('-', '_').replace('+', '_')}_{k}"] = v
        if g:  # 0 means the out-of-fold selection chose no smoothing
            metrics[f"{name.lower().replace('-', '_').replace('+', '_')}_length_scale"] = (
                model.gbp_length_scale_ or 0.0
            )
        rows.append([name, m["rmse_m"], m["mae_m"], m["coverage68"], m["coverage95"]])
        if m["rmse_m"] < best:
            best, best_scans, best_name = m["rmse_m"], scans, name
    atomic_write_npz(
        out / "predicted_scans.npz",
        bearing=test.bearing,
        poses=test.poses,
        range=np.array([s.range for s in best_scans]),
        range_var=np.array([s.range_var for s in best_scans]),
        true_range=test.ranges,
    )
    # reflection maps on the test poses: predictions of the best model vs the true ranges
    segs = office.obstacles()[0].reshape(-1, 2)
    lo, hi = segs.min(0) - 0.5, segs.max(0) + 0.5
    # the test world's obstacles drawn over both maps (none for a loaded run)
    world_segs = test.world.obstacles()[0] if (test.world.walls or test.world.boxes) else None
    maps = []
    for use_pred in (True, False):
        g = GridMap.zeros(*(hi - lo), 0.25, origin=SE2(*lo, 0.0), reflection=True)
        for pose, scan, true in zip(test.poses, best_scans, test.ranges, strict=True):
            s = (
                scan
                if use_pred
                else RangeScan(test.bearing, np.minimum(true, max_range), np.full(len(true), 1e-4))
            )
            integrate_beams(g, pose, s, max_range=max_range)
        maps.append(g)
    cmp = compare_maps(maps[0], maps[1], tolerance=1)
    metrics.update({f"map_{k}": v for k, v in cmp.items()})
    meta = run_meta(
        "range",
        train=str(train_run or "simulated office"),
        test=str(test_run or "simulated office, moved furniture and lighting"),
        best=best_name,
        seed=seed,
    )
    write_metrics(out / "metrics.json", metrics, meta)

    report = Report(
        "robopercept range",
        meta={"train images": len(train.panoramas), "test images": len(test.panoramas)},
    )
    s = report.section("Range from a single omnidirectional image")
    s.table(rows, ["configuration", "RMSE [m]", "MAE [m]", "68 % coverage", "95 % coverage"])
    s.text(
        f"Best: {best_name}. Reflection map from its predictions against the map from the true "
        f"ranges, on the {int(cmp['cells'])} cells both observe: occupied cells (p >= 0.5, 1 "
        f"cell tolerance) precision {cmp['occupied_precision']:.2f}, recall "
        f"{cmp['occupied_recall']:.2f}; correlation of the probabilities "
        f"{cmp['probability_correlation']:.2f} (cell-wise agreement "
        f"{100 * cmp['cell_agreement']:.1f} %, lenient: most cells are free in both)."
    )
    mu = np.concatenate([x.range for x in best_scans])
    err = mu - yte
    fig, ax = new_figure(size=(6.0, 3.4))
    ax.hist(err[np.isfinite(err)], bins=60, color="#4477aa")
    ax.set_xlabel("predicted - true range [m]")
    ax.set_title(f"Error histogram ({best_name})")
    s.figure(save_figure(fig), "Range error histogram")
    fig, ax = new_figure(size=(7.0, 3.4))
    sc = best_scans[0]
    ax.plot(
        np.degrees(test.bearing), np.minimum(test.ranges[0], max_range), "k-", lw=1, label="true"
    )
    ax.plot(np.degrees(test.bearing), sc.range, "r-", lw=1, label="predicted")
    sd = np.sqrt(sc.range_var)
    ax.fill_between(
        np.degrees(test.bearing),
        sc.range - 1.96 * sd,
        sc.range + 1.96 * sd,
        color="r",
        alpha=0.15,
        label="95 %",
    )
    ax.set_xlabel("bearing [deg]")
    ax.set_ylabel("range [m]")
    ax.legend(fontsize=8)
    s.figure(save_figure(fig), "Predicted vs true scan (first test image)")
    fig, axes = new_figure(1, 2, size=(11.0, 4.4))
    res = maps[0].resolution
    ext = [lo[0], lo[0] + maps[0].shape[1] * res, lo[1], lo[1] + maps[0].shape[0] * res]
    for ax, g, title in zip(axes, maps, ("from predicted ranges", "from true ranges"), strict=True):
        seen_g = (g.hits + g.misses) >= 1.0
        img = np.where(seen_g, g.probability(), np.nan)
        im = ax.imshow(img, origin="lower", cmap="gray_r", vmin=0, vmax=1, extent=ext)
        if world_segs is not None:
            ax.plot(
                world_segs[:, [0, 2]].T,
                world_segs[:, [1, 3]].T,
                "-",
                color="#ee7733",
                lw=0.6,
                alpha=0.7,
            )
        ax.plot(test.poses[:, 0], test.poses[:, 1], "b.", ms=4)
        ax.set_title(f"Reflection map {title}", fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y [m]")
    fig.colorbar(im, ax=list(axes), shrink=0.8, label="reflection probability")
    s.figure(
        save_figure(fig),
        "Reflection probability maps, same scale (orange: the test world's obstacles, blue: test poses)",
    )
    path = report.write(out / "report.html")
    files = {
        "predicted_scans": out / "predicted_scans.npz",
        "metrics": out / "metrics.json",
        "report": path,
    }
    result = RangingResult(best_name, best_scans, maps[0], maps[1])
    return PipelineRun(out, metrics, path, files, result, report, meta=meta, truth=test)
