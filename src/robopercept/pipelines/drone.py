"""Drone vision pipeline: windows to fly through (centre, polygon, metric area, distance) and
people (a ``proceed`` signal once a person is seen for ``k`` consecutive frames).

Default input: a rendered fly-by of the simulator's ``facade`` scenario (distances 3–9 m, yaw up
to ±25°) with range-sensor distances and ground truth from the renderer's instance masks.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.calib.metric_area import (
    area_fronto,
    area_on_plane,
    common_normal,
    fit_reference_scale,
    polygon_area_px,
)
from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.atomic import atomic_write_bytes, atomic_write_text
from robopercept.core.errors import InvalidInputError
from robopercept.detect.person import HaarDetector, HogPersonDetector
from robopercept.detect.window import WindowDetector
from robopercept.pipelines._common import run_meta, write_metrics
from robopercept.types import Detections
from robopercept.types.boxes import box_iou
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["DroneRun", "run_drone", "simulated_flyby"]


@dataclass
class _Frame:
    image: np.ndarray
    distance: float
    gt_windows: np.ndarray  # (G, 4) xyxy of fully visible windows
    gt_areas: np.ndarray  # (G,) m²
    gt_person: bool
    ignore: np.ndarray  # (I, 4) visible boxes of clipped or occluded windows


@dataclass
class DroneRun:
    metrics: dict[str, float]
    report_path: Path
    report: Report
    proceed: bool


def simulated_flyby(
    n_frames: int = 40, seed: int = 0, camera: PinholeCamera | None = None
) -> tuple[PinholeCamera, Iterator[_Frame]]:
    """Rendered facade fly-by frames with their range reading and ground truth."""
    from robopercept.calib.synthetic import default_camera
    from robopercept.sim.render import render, scene_from_world
    from robopercept.sim.run import facade_range, flyby_trajectory
    from robopercept.sim.world import load_scenario

    world = load_scenario("facade")
    scene = scene_from_world(world)
    cam = default_camera() if camera is None else camera
    _, poses = flyby_trajectory(world, n_frames, 10.0, distance=(2.0, 10.0), yaw_deg=30.0)
    target = world.targets[0]
    rng = np.random.default_rng(seed)

    def frames() -> Iterator[_Frame]:
        for T in poses:
            res = render(scene, cam, T, noise_std=1.5, rng=rng)
            ids = {v: k for k, v in res.labels.items()}
            boxes, areas, ignore = [], [], []
            for j, win in enumerate(target.windows):
                m = res.instance == ids[f"window:0:{j}"]
                if not m.any():
                    continue
                ys, xs = np.nonzero(m)
                visible = [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
                hw = win.size / 2
                c = (
                    np.array([[-hw[0], -hw[1]], [hw[0], -hw[1]], [hw[0], hw[1]], [-hw[0], hw[1]]])
                    + win.center
                )
                uv, valid = cam.project(
                    T.inverse().act(target.world_T_target.act(np.c_[c, np.full(4, 0.005)]))
                )
                # ground truth: windows fully inside the image and not hidden by people; the
                # others are "don't care" (detecting them is neither right nor wrong)
                if (
                    not valid.all()
                    or not cam.in_image(uv).all()
                    or m.sum() < 0.95 * polygon_area_px(uv)
                ):
                    ignore.append(visible)
                    continue
                boxes.append(visible)
                areas.append(win.area)
            person = any(
                res.labels[int(i)].startswith("person") for i in np.unique(res.instance) if i
            )
            yield _Frame(
                res.image,
                facade_range(world, T),
                np.array(boxes, dtype=np.float64).reshape(-1, 4),
                np.array(areas),
                person,
                np.array(ignore, dtype=np.float64).reshape(-1, 4),
            )

    return cam, frames()


def _real_source(
    source: str | Path, camera: PinholeCamera | None, distance: float | None, bad: list[int]
) -> tuple[PinholeCamera, Iterator[_Frame], int]:
    import cv2

    src = str(source)
    p = Path(src)
    if p.is_dir():
        files = sorted(
            f for f in p.iterdir() if f.suffix.lower() in (".jpg", ".jpeg", ".png", ".bmp")
        )
        if not files:
            raise InvalidInputError(f"{p}: no images found")
        first = cv2.imread(str(files[0]))
        n = len(files)

        def read() -> Iterator[np.ndarray | None]:
            for f in files:
                yield cv2.imread(str(f))

    else:
        cap = cv2.VideoCapture(int(src) if src.isdigit() else src)
        if not cap.isOpened():
            raise InvalidInputError(f"{src}: cannot open as a video or camera")
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) or 0
        ok, first = cap.read()
        cap.release()
        if not ok:
            raise InvalidInputError(f"{src}: the video has no readable frame")

        def read() -> Iterator[np.ndarray | None]:
            c = cv2.VideoCapture(int(src) if src.isdigit() else src)
            misses = 0
            while misses < 30:
                ok, img = c.read()
                if not ok:
                    if c.get(cv2.CAP_PROP_POS_FRAMES) >= n > 0:
                        break
                    misses += 1
                    yield None
                    continue
                misses = 0
                yield img
            c.release()

    if first is None:
        raise InvalidInputError(f"{src}: first frame is not readable")
    h, w = first.shape[:2]
    f_px = 0.5 * w / np.tan(np.deg2rad(30))
    cam = camera or PinholeCamera(
        [[f_px, 0, (w - 1) / 2], [0, f_px, (h - 1) / 2], [0, 0, 1]], np.zeros(5), (w, h)
    )
    empty = np.zeros((0, 4))

    def frames() -> Iterator[_Frame]:
        for img in read():
            if img is None or img.shape[:2] != (h, w):
                bad[0] += 1
                continue
            yield _Frame(
                img,
                float("nan") if distance is None else float(distance),
                empty,
                np.zeros(0),
                False,
                empty,
            )

    return cam, frames(), n


def _person_detector(name: str) -> Any:
    if name == "hog":
        return HogPersonDetector()
    if name in ("haar", "haar-fullbody"):
        return HaarDetector("fullbody")
    if name == "haar-upperbody":
        return HaarDetector("upperbody")
    if name == "none":
        return None
    if name.startswith("onnx:"):
        from robopercept.detect.dnn import OnnxDetector

        return OnnxDetector(name[5:], ignore=())
    raise InvalidInputError(
        f"person detector: expected hog, haar, haar-upperbody or none, got {name!r} (or onnx:MODEL.onnx)"
    )


def run_drone(
    out: str | Path,
    n_frames: int = 40,
    seed: int = 0,
    person: str = "hog",
    person_threshold: float = 0.6,
    k_consecutive: int = 3,
    reference_images: int = 2,
    frame_every: int = 5,
    progress: Callable[[int, int], None] | None = None,
    source: str | Path | None = None,
    camera: PinholeCamera | None = None,
    distance: float | None = None,
) -> DroneRun:
    """Run the window/person pipeline and write ``detections.jsonl``, ``frames/``,
    ``metrics.json`` and ``report.html``. ``source``: None (the simulated fly-by), a video file,
    an image folder or a camera index; real sources have no ground truth, take the window
    distance from ``distance`` (m, constant; metric areas are NaN without it) and the intrinsics
    from ``camera`` (default: a 60° field-of-view guess). Unreadable frames are counted and skipped."""
    import cv2

    out = Path(out)
    bad_frames = [0]
    if source is None:
        cam, frames = simulated_flyby(n_frames, seed)
        source_name = f"simulated facade fly-by, {n_frames} frames, seed {seed}"
    else:
        cam, frames, n_frames = _real_source(source, camera, distance, bad_frames)
        source_name = str(source)
    wdet = WindowDetector()
    pdet = _person_detector(person)
    lines: list[str] = []
    tp = fp = fn = 0
    err_plane, err_fronto, ref_rows = [], [], []
    streak, proceed, proceed_frame = 0, False, -1
    person_frames = person_hits = 0
    samples: list[tuple[int, bytes]] = []
    for f, fr in enumerate(frames, 1):
        wins = wdet.detect(fr.image)
        normal = common_normal(wins.polygon or [], cam)
        rec = []
        for k in range(len(wins)):
            poly = wins.polygon[k]  # type: ignore[index]
            a_px = float(wins.data["area_px"][k])
            if np.isfinite(fr.distance) and normal is not None:
                a_m2 = area_on_plane(poly, cam, fr.distance, normal)
            elif np.isfinite(fr.distance):
                a_m2 = float(area_fronto(a_px, fr.distance, cam.fx, cam.fy))
            else:
                a_m2 = float("nan")
            rec.append(
                {
                    "centre": [round(float(v), 2) for v in wins.data["centre"][k]],
                    "polygon": np.round(poly, 2).tolist(),
                    "area_px": round(a_px, 1),
                    "area_m2": round(a_m2, 5),
                    "distance_m": round(float(fr.distance), 4),
                    "score": round(float(wins.score[k]), 4),
                }
            )
        iou = box_iou(fr.gt_windows, wins.xyxy)
        matched_det = set()
        for g in range(len(fr.gt_windows)):
            j = int(np.argmax(iou[g])) if iou.shape[1] else -1
            if j >= 0 and iou[g, j] >= 0.5 and j not in matched_det:
                matched_det.add(j)
                tp += 1
                truth = fr.gt_areas[g]
                err_plane.append(100 * (rec[j]["area_m2"] - truth) / truth)
                err_fronto.append(
                    100
                    * (float(area_fronto(rec[j]["area_px"], fr.distance, cam.fx, cam.fy)) - truth)
                    / truth
                )
                # foreshortening-corrected "pixel" area: the polygon's area on its plane at 1 m,
                # in px² at the camera's focal lengths (so the fronto formula applies to it)
                a_corr = (
                    area_on_plane(wins.polygon[j], cam, 1.0, normal) * cam.fx * cam.fy
                    if normal is not None
                    else rec[j]["area_px"]
                )  # type: ignore[index]
                ref_rows.append((rec[j]["area_px"], fr.distance, truth, a_corr))
            else:
                fn += 1
        ign = box_iou(fr.ignore, wins.xyxy).max(axis=0, initial=0.0) if len(wins) else np.zeros(0)
        fp += sum(1 for j in range(len(wins)) if j not in matched_det and ign[j] < 0.3)
        persons = pdet.detect(fr.image) if pdet is not None else Detections.empty()
        strong = persons[persons.score >= person_threshold]
        streak = streak + 1 if len(strong) else 0
        if streak >= k_consecutive and not proceed:
            proceed, proceed_frame = True, f
        person_frames += int(fr.gt_person)
        person_hits += int(fr.gt_person and len(strong) > 0)
        lines.append(
            json.dumps(
                {
                    "frame": f,
                    "windows": rec,
                    "persons": [
                        {"xyxy": np.round(b, 1).tolist(), "score": round(float(s), 4)}
                        for b, s in zip(strong.xyxy, strong.score, strict=True)
                    ],
                    "proceed": proceed,
                }
            )
        )
        if frame_every > 0 and (f - 1) % frame_every == 0:
            vis = fr.image.copy()
            for r in rec:
                cv2.polylines(
                    vis, [np.round(np.array(r["polygon"])).astype(np.int32)], True, (0, 255, 0), 2
                )
                cv2.putText(
                    vis,
                    f"{r['area_m2']:.2f} m2",
                    tuple(int(v) for v in r["centre"]),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.45,
                    (0, 255, 255),
                    1,
                    cv2.LINE_AA,
                )
            for b in strong.xyxy:
                cv2.rectangle(
                    vis, tuple(int(v) for v in b[:2]), tuple(int(v) for v in b[2:]), (0, 0, 255), 2
                )
            _, buf = cv2.imencode(".png", vis)
            atomic_write_bytes(out / "frames" / f"frame_{f:05d}.png", buf.tobytes())
            if len(samples) < 3:
                samples.append((f, buf.tobytes()))
        if progress:
            progress(f, n_frames)
    atomic_write_text(out / "detections.jsonl", "\n".join(lines) + "\n")

    refs = np.array(ref_rows).reshape(-1, 4)
    ref_err: dict[int, float] = {}
    fronto_ref_err: dict[int, float] = {}
    lin_err: dict[int, float] = {}

    def med_err(pred: np.ndarray, truth: np.ndarray) -> float:
        return float(np.median(np.abs(100 * (pred - truth) / truth)))

    for r in range(1, 6):
        if len(refs) > r:
            ref, rest = refs[:r], refs[r:]
            k = fit_reference_scale(ref[:, 3], ref[:, 1], ref[:, 2])
            kf = fit_reference_scale(ref[:, 0], ref[:, 1], ref[:, 2])
            kl = fit_reference_scale(ref[:, 0], ref[:, 1], ref[:, 2], linear=True)
            ref_err[r] = med_err(k * rest[:, 3] * rest[:, 1] ** 2, rest[:, 2])
            fronto_ref_err[r] = med_err(kf * rest[:, 0] * rest[:, 1] ** 2, rest[:, 2])
            lin_err[r] = med_err(kl * rest[:, 0] * rest[:, 1], rest[:, 2])
    metrics: dict[str, float] = {
        "frames": n_frames,
        "bad_frames": bad_frames[0],
        "window_recall": tp / max(1, tp + fn),
        "window_precision": tp / max(1, tp + fp),
        "window_tp": tp,
        "window_fp": fp,
        "window_fn": fn,
        "area_err_median_pct": float(np.median(np.abs(err_plane))) if err_plane else float("nan"),
        "area_err_p90_pct": float(np.percentile(np.abs(err_plane), 90))
        if err_plane
        else float("nan"),
        "area_err_fronto_median_pct": float(np.median(np.abs(err_fronto)))
        if err_fronto
        else float("nan"),
        "proceed": int(proceed),
        "proceed_frame": proceed_frame,
        "person_frame_recall": person_hits / max(1, person_frames),
    }
    if tp + fn == 0:  # no ground truth (real footage): only what was detected
        for k in [
            k
            for k in metrics
            if k.startswith(
                (
                    "window_recall",
                    "window_precision",
                    "window_tp",
                    "window_fn",
                    "area_err",
                    "person_frame",
                )
            )
        ]:
            del metrics[k]
        metrics["windows_detected"] = sum(len(json.loads(line)["windows"]) for line in lines)
    if reference_images in ref_err:
        metrics["area_err_reference_median_pct"] = ref_err[reference_images]
        metrics["area_err_reference_fronto_median_pct"] = fronto_ref_err[reference_images]
        metrics["area_err_reference_linear_median_pct"] = lin_err[reference_images]
    meta = run_meta(
        "drone",
        source=source_name,
        person_detector=person,
        person_threshold=person_threshold,
        k_consecutive=k_consecutive,
        reference_images=reference_images,
    )
    write_metrics(out / "metrics.json", metrics, meta)

    report = Report("robopercept drone", meta={"frames": n_frames, "seed": seed})
    s = report.section("Drone vision: windows and people")
    s.status(
        bool(proceed),
        f"proceed = {proceed}"
        + (
            f" (from frame {proceed_frame})"
            if proceed
            else " (no person seen for k consecutive frames)"
        ),
    )
    s.table(metrics)
    if err_plane:
        fig, ax = new_figure(size=(6.4, 3.6))
        d = refs[:, 1]
        ax.scatter(d, err_plane, s=10, label="plane + range (ours)")
        ax.scatter(d, err_fronto, s=10, marker="x", label="fronto-parallel A_px Z²/(fx fy)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("distance [m]")
        ax.set_ylabel("area error [%]")
        ax.legend(fontsize=8)
        s.figure(save_figure(fig), "Window area error vs distance")
    if ref_err:
        fig, ax = new_figure(size=(6.4, 3.6))
        ax.plot(
            list(ref_err),
            list(ref_err.values()),
            "o-",
            label="A = k A_plane Z² (foreshortening corrected)",
        )
        ax.plot(list(fronto_ref_err), list(fronto_ref_err.values()), "^-", label="A = k A_px Z²")
        ax.plot(list(lin_err), list(lin_err.values()), "s--", label="seed: A = k A_px Z")
        ax.set_xlabel("reference images")
        ax.set_ylabel("median |area error| [%]")
        ax.legend(fontsize=8)
        s.figure(save_figure(fig), "Reference-image calibration: error vs number of references")
    for f, png in samples:
        s.figure(png, f"frame {f}")
    path = report.write(out / "report.html")
    return DroneRun(metrics, path, report, proceed)
