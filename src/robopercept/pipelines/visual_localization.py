"""Visual localization pipeline: camera frames + odometry -> tracked objects -> visual SLAM.

``robopercept localize [DIR|VIDEO] --camera camera.yaml --odometry odometry.csv``: the colour
blob detector finds the landmark objects, the identity-keeping tracker follows them, each
tracked box centre is a pixel observation of a 3-D landmark, and EKF-SLAM or FastSLAM 2.0
(:func:`robopercept.slam.visual_slam.visual_slam`) estimates the camera's path and the map.
With no input it runs the simulated fly-through of the ``office`` (truth known), optionally
with injected missed detections and identity switches.

Outputs: ``trajectory.tum`` (the camera body frame: x forward, z up), ``landmarks.csv``
(3-D, with covariance), ``tracks.txt`` (MOTChallenge), ``metrics.json``, ``trajectory.png``
(estimate, truth, dead reckoning, landmarks with 2-sigma ellipses), ``errors.png`` (position
error and NEES over time) and ``report.html``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from robopercept.camera import PinholeCamera, load_camera
from robopercept.core.atomic import atomic_write_bytes, atomic_write_text
from robopercept.core.errors import InvalidInputError
from robopercept.eval.trajectory import (
    absolute_trajectory_error,
    landmark_rmse,
    nees,
    relative_pose_error,
)
from robopercept.geometry import SE3
from robopercept.geometry.angles import wrap_angle
from robopercept.io.tum import read_tum, se2_to_tum, write_tum
from robopercept.pipelines._common import (
    PipelineRun,
    Progress,
    run_meta,
    stage_progress,
    staged,
    write_metrics,
)
from robopercept.sim.run import ROBOT_T_OPTICAL
from robopercept.slam.result import SlamResult
from robopercept.slam.sightings import SightingCollector
from robopercept.slam.visual_log import VisualLog
from robopercept.slam.visual_slam import METHODS, visual_slam
from robopercept.types import Landmarks, Trajectory
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["read_odometry", "run_visual_localization", "score_visual"]

#: the fly-through's camera: 640x480, 80 deg horizontal field of view, mild barrel distortion
SIM_CAMERA = PinholeCamera(
    np.array([[380.0, 0.0, 319.5], [0.0, 380.0, 239.5], [0.0, 0.0, 1.0]]),
    np.array([-0.12, 0.05, 0.0, 0.0, 0.0]),
    (640, 480),
    name="flythrough",
)


def read_odometry(path: str | Path, n_frames: int) -> np.ndarray:
    """Read odometry increments from a CSV file.

    Odometry increments ``(n_frames - 1, 3)`` (rot1, trans, rot2) from a CSV with a header
    naming ``rot1,trans,rot2`` (as ``robopercept sim`` writes ``odometry.csv``): one row per
    frame after the first. Errors name the file and line.
    """
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError(f"odometry: no such file {p}")
    lines = p.read_text(encoding="utf-8", errors="replace").splitlines()
    if not lines:
        raise InvalidInputError(f"{p}: empty odometry file")
    head = [h.strip() for h in lines[0].split(",")]
    try:
        cols = [head.index(c) for c in ("rot1", "trans", "rot2")]
    except ValueError:
        raise InvalidInputError(
            f"{p}:1: expected a header with rot1,trans,rot2, got {lines[0]!r}"
        ) from None
    rows = []
    for n, line in enumerate(lines[1:], 2):
        if not line.strip():
            continue
        parts = line.split(",")
        try:
            vals = [float(parts[c]) for c in cols]
        except (ValueError, IndexError):
            raise InvalidInputError(
                f"{p}:{n}: expected numbers in rot1,trans,rot2, got {line!r}"
            ) from None
        if not all(np.isfinite(vals)):
            raise InvalidInputError(f"{p}:{n}: odometry is not finite: {line!r}")
        rows.append(vals)
    if len(rows) != n_frames - 1:
        raise InvalidInputError(
            f"{p}: {len(rows)} odometry rows for {n_frames} frames (expected one per frame after the first)"
        )
    return np.array(rows).reshape(-1, 3)


def _bag_odometry(source: Path, topic: str, stamps: np.ndarray) -> np.ndarray:
    """Odometry increments ``(T-1, 3)`` between the frames from a bag's ``nav_msgs/Odometry``.

    Poses are interpolated at the frame stamps; every frame must lie within the odometry's span.
    """
    from robopercept.io.datasets.slamlog import odometry_between
    from robopercept.io.rosbag import bag_odometry

    odo = bag_odometry(source, topic)
    out = (stamps < odo.stamp[0] - 1e-9) | (stamps > odo.stamp[-1] + 1e-9)
    if out.any():
        raise InvalidInputError(
            f"{source}: {int(out.sum())} of {len(stamps)} frames lie outside the odometry of "
            f"{topic!r} ({odo.stamp[0]:.3f}-{odo.stamp[-1]:.3f} s; frames "
            f"{stamps[0]:.3f}-{stamps[-1]:.3f} s)"
        )
    return odometry_between(odo.interpolate(np.clip(stamps, odo.stamp[0], odo.stamp[-1])).poses)


def _user_log(
    source: Path,
    camera_path: Path | None,
    odometry_path: Path | None,
    camera_height: float,
    collector_args: dict[str, object],
    progress: Progress | None,
    topic: str | None = None,
    odom_topic: str = "/odom",
) -> tuple[VisualLog, SightingCollector]:
    from robopercept.detect.colorblobs import ColorBlobDetector
    from robopercept.io.rosbag import is_bag
    from robopercept.io.video import open_source

    bag = is_bag(source)
    src = open_source(source, topic=topic)
    if camera_path is not None:
        cam = load_camera(camera_path)
    elif bag and src.camera is not None:
        cam, camera_path = src.camera, Path(f"{source} (CameraInfo)")
    else:
        raise InvalidInputError(
            f"localize {source}: images need the camera's intrinsics (--camera camera.yaml"
            + (", or a CameraInfo topic beside the image topic)" if bag else ")")
        )
    if odometry_path is None and not bag:
        raise InvalidInputError(
            f"localize {source}: visual SLAM needs odometry (--odometry odometry.csv): one "
            "camera alone cannot give the metric scale"
        )
    if not isinstance(cam, PinholeCamera):
        raise InvalidInputError(f"{camera_path}: visual localization needs a pinhole camera")
    size = src.first_size()
    if tuple(cam.size) != tuple(size):
        raise InvalidInputError(
            f"{camera_path}: the camera is {cam.size[0]}x{cam.size[1]} but the frames of "
            f"{source} are {size[0]}x{size[1]}"
        )
    frames = list(src)
    if len(frames) < 2:
        raise InvalidInputError(f"{source}: need at least 2 readable frames, got {len(frames)}")
    stamps = np.array([fr.stamp for fr in frames])
    if odometry_path is not None:
        odo = read_odometry(odometry_path, len(frames))
    else:
        if np.any(np.diff(stamps) <= 0):
            raise InvalidInputError(f"{source}: frame stamps are not increasing")
        odo = _bag_odometry(source, odom_topic, stamps)
    s = cam.size[0] / 640.0
    det = ColorBlobDetector(min_area=max(int(60 * s * s), 8))
    col = SightingCollector(det, cam.size, class_key="hue_bin", **collector_args)  # type: ignore[arg-type]
    for k, fr in enumerate(frames):
        col.add(k, fr.image)
        if progress:
            progress("detect+track", k + 1, len(frames))
    a = col.arrays()
    if np.any(np.diff(stamps) <= 0):
        stamps = np.arange(len(frames)) / (src.frame_rate or 10.0)
    log = VisualLog(
        str(source),
        stamps,
        odo,
        np.zeros(3),
        a["step"],
        a["track"],
        a["cls"],
        a["uv"],
        cam,
        SE3(ROBOT_T_OPTICAL, [0.0, 0.0, camera_height]),
        box_height=a["box_height"],
    )
    return log, col


def score_visual(log: VisualLog, res: SlamResult) -> dict[str, float]:
    """Score a visual SLAM result against the log's truth.

    ATE (rigid SE(3) alignment of the camera path), RPE, dead reckoning's ATE, NEES and, with
    true object ids, the landmark RMSE over the localised landmarks (:func:`localised`; each
    named by the object most of its sightings show, the most-seen one per object; duplicates
    counted) and the association purity.
    """
    out: dict[str, float] = {}
    if log.truth_poses is None:
        return out
    h = log.robot_T_camera.translation[2]
    truth = _se3(Trajectory(log.stamp, log.truth_poses), h)
    est = _se3(res.trajectory, h)
    dr = _se3(Trajectory(log.stamp, log.dead_reckoning()), h)
    ate = absolute_trajectory_error(est, truth, align="rigid")
    ate_dr = absolute_trajectory_error(dr, truth, align="rigid")
    out.update(
        ate_m=ate.rmse,
        ate_max_m=ate.max,
        ate_dead_reckoning_m=ate_dr.rmse,
        ate_ratio_to_dead_reckoning=ate.rmse / max(ate_dr.rmse, 1e-12),
        rpe_1s_m=relative_pose_error(
            est, truth, delta=max(round(1.0 / float(np.median(np.diff(log.stamp)))), 1)
        ).trans_rmse,
    )
    e = res.trajectory.poses - log.truth_poses
    e[:, 2] = wrap_angle(e[:, 2])
    ne = nees(e, res.trajectory.cov)
    lo, hi = chi2.ppf([0.025, 0.975], 3)
    out.update(
        nees_mean=float(np.mean(ne)),
        nees_median=float(np.median(ne)),
        nees_in_95=float(np.mean((ne >= lo) & (ne <= hi))),
    )
    if log.true_id is not None and log.truth_landmarks is not None:
        lab = res.meta["association"]
        used = (lab >= 0) & (log.true_id >= 0)
        named: dict[int, int] = {}
        for lid in res.landmarks.ids:
            t = log.true_id[(lab == lid) & (log.true_id >= 0)]
            if len(t):
                v, c = np.unique(t, return_counts=True)
                named[int(lid)] = int(v[np.argmax(c)])
        out["association_purity"] = (
            float(
                np.mean(
                    [
                        named.get(int(a), -2) == int(t)
                        for a, t in zip(lab[used], log.true_id[used], strict=True)
                    ]
                )
            )
            if used.any()
            else float("nan")
        )
        loc = localised(res.landmarks)
        out["landmarks_localised"] = int(loc.sum())
        sel = [n for n, lid in enumerate(res.landmarks.ids) if int(lid) in named and loc[n]]
        if sel:
            tid = np.array([named[int(res.landmarks.ids[n])] for n in sel])
            sightings = res.landmarks.data["sightings"][sel]
            order = np.lexsort((-sightings, tid))  # per object, the landmark seen most
            first = order[np.r_[True, tid[order][1:] != tid[order][:-1]]]
            lm = Landmarks(tid[first], xyz=res.landmarks.xyz[np.array(sel)[first]])  # type: ignore[index]
            # align the map with the trajectory's alignment (not its own), as SLAM maps are scored
            R, t = ate.rotation, ate.translation
            lm = Landmarks(lm.ids, xyz=lm.xyz @ R.T + t)  # type: ignore[operator]
            rmse, n, errs = landmark_rmse(lm, log.truth_landmarks, align=False)
            out.update(
                landmark_rmse_m=rmse,
                landmark_median_m=float(np.median(errs)) if len(errs) else float("nan"),
                landmarks_matched=n,
                duplicate_landmarks=len(sel) - len(first),
            )
            out["objects_seen"] = len(np.unique(log.true_id[log.true_id >= 0]))
    return out


#: a landmark is "localised" when its position's largest standard deviation is at most this (m)
LOCALISED_SD = 0.5


def localised(lm: Landmarks) -> np.ndarray:
    """Mask ``(L,)`` of the landmarks whose largest position sd is at most ``LOCALISED_SD``."""
    if not len(lm) or lm.cov is None:
        return np.zeros(len(lm), dtype=bool)
    return np.sqrt(np.linalg.eigvalsh(lm.cov)[:, -1]) <= LOCALISED_SD


def _se3(traj: Trajectory, height: float) -> Trajectory:
    """Planar poses as TUM rows of a frame ``height`` m above the floor."""
    rows = se2_to_tum(traj.poses)
    rows[:, 2] = height
    return Trajectory(traj.stamp, rows)


@staged("camera", "odometry", "reference")
def run_visual_localization(
    source: str | Path | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    camera: str | Path | None = None,
    odometry: str | Path | None = None,
    reference: str | Path | None = None,
    method: str = "ekf-slam",
    particles: int = 100,
    sigma_px: float = 3.0,
    camera_height: float = 0.75,
    world: str = "office",
    length: float = 30.0,
    rate: float = 10.0,
    miss_rate: float = 0.0,
    switch_rate: float = 0.0,
    image_scale: float = 1.0,
    aspect: tuple[float, float] | None = (6.0, 9.0),
    topic: str | None = None,
    odom_topic: str = "/odom",
) -> PipelineRun[SlamResult]:
    """Localize a camera from its frames and odometry with visual SLAM.

    Parameters
    ----------
    source : path, optional
        A folder of images, a video or a ROS bag; None runs the simulated fly-through of
        ``world`` (``length`` m at ``rate`` frames/s, the 640x480 camera scaled by
        ``image_scale``).
    camera, odometry : path
        ``camera.yaml`` (its size must match the frames) and ``odometry.csv`` (rot1, trans,
        rot2 per frame after the first); needed with a folder or video. A bag supplies them
        when not given: the image topic's ``CameraInfo`` and ``odom_topic``'s
        ``nav_msgs/Odometry`` interpolated at the frames' stamps.
    topic, odom_topic : str
        A bag's image topic (None: its only one) and odometry topic.
    reference : path, optional
        A TUM file with the true poses of the frames (scored against; planar yaw).
    method : {"ekf-slam", "fastslam2"}
        The estimator (``particles`` for FastSLAM).
    sigma_px : float
        Box-centre standard deviation per axis at 640 px image width (scaled with the width).
    camera_height : float
        m; the camera looks forward, level, at this height (user input).
    aspect : (lo, hi) or None
        Only boxes with height / width in this range are observations (the colour posts are
        7.5: a box of another shape is a partial occlusion or two posts merged); None keeps all.
    miss_rate, switch_rate : float
        Injected missed detections and identity switches (see
        :class:`~robopercept.slam.sightings.SightingCollector`).
    """
    if method not in METHODS:
        raise InvalidInputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    out = Path(out)
    faults = {"miss_rate": miss_rate, "switch_rate": switch_rate}
    if miss_rate or switch_rate:
        from robopercept.core.rng import make_rng

        faults["rng"] = make_rng(seed + 31337)  # type: ignore[assignment]
    if source is None:
        from robopercept.sim.flythrough import make_flythrough, scaled_camera

        cam = scaled_camera(SIM_CAMERA, image_scale) if image_scale != 1.0 else SIM_CAMERA
        fl = make_flythrough(
            world, seed=seed, length=length, rate=rate, camera=cam, camera_height=camera_height
        )
        log, col = fl.visual_log(
            aspect=aspect,
            miss_rate=miss_rate,
            switch_rate=switch_rate,
            progress=stage_progress(progress, "render+detect+track"),
        )
        name = f"simulated {world} fly-through ({fl.path_length:.1f} m, seed {seed})"
    else:
        args = {**faults, "aspect": aspect}
        log, col = _user_log(
            Path(source),
            Path(camera) if camera else None,
            Path(odometry) if odometry else None,
            camera_height,
            args,
            progress,
            topic,
            odom_topic,
        )
        name = str(source)
        if reference is not None:
            ref = read_tum(reference, planar=True)
            if len(ref) != log.steps:
                raise InvalidInputError(f"{reference}: {len(ref)} poses for {log.steps} frames")
            log.truth_poses = ref.poses
            log.start = ref.poses[0].copy()
    sig = sigma_px * log.camera.size[0] / 640.0
    t0 = time.perf_counter()
    res = visual_slam(
        log,
        method=method,
        sigma_px=sig,
        n_particles=particles,
        seed=seed,
        progress=stage_progress(progress, "slam"),
    )
    secs = time.perf_counter() - t0
    c = res.counters
    metrics: dict[str, float] = {
        "frames": log.steps,
        "sightings": len(log.step),
        "tracks": len(np.unique(log.track)),
        "landmarks": len(res.landmarks),
        "merged": c.get("merged", 0),
        "split": c.get("split", 0),
        "gated": c.get("gated", 0),
        "slam_ms_per_frame": 1e3 * secs / log.steps,
        "injected_fragments": sum(e.kind == "fragment" for e in col.injected),
        "injected_swaps": sum(e.kind == "swap" for e in col.injected),
    }
    metrics.update(score_visual(log, res))
    files = {
        "trajectory": write_tum(
            out / "trajectory.tum", _se3(res.trajectory, log.robot_T_camera.translation[2])
        )
    }
    files["landmarks"] = _write_landmarks(out / "landmarks.csv", res.landmarks)
    files["tracks"] = col.write_tracks(out / "tracks.txt")
    meta = run_meta(
        "localize",
        input=name,
        method=method,
        particles=particles if method == "fastslam2" else None,
        sigma_px=sig,
        camera_height=camera_height,
        seed=seed,
        miss_rate=miss_rate,
        switch_rate=switch_rate,
        counters={k: int(v) for k, v in c.items()},
    )
    files["metrics"] = write_metrics(out / "metrics.json", metrics, meta)
    figs = {"trajectory.png": _trajectory_figure(log, res), "errors.png": _error_figure(log, res)}
    for fname, png in figs.items():
        files[fname] = atomic_write_bytes(out / fname, png)
    report = Report(
        "robopercept localize (visual)",
        meta={"method": method, "version": meta["robopercept_version"]},
    )
    s = report.section(f"Visual localization: {method} on {name}")
    txt = f"{log.steps} frames, {len(log.step)} sightings of {metrics['tracks']} tracks, {len(res.landmarks)} landmarks"
    if "ate_m" in metrics:
        txt += (
            f"; ATE {metrics['ate_m']:.3f} m after rigid alignment "
            f"({100 * metrics['ate_ratio_to_dead_reckoning']:.0f} % of dead reckoning's "
            f"{metrics['ate_dead_reckoning_m']:.3f} m), mean NEES {metrics['nees_mean']:.2f}"
        )
    s.text(txt + ".")
    s.table(metrics)
    for fname, png in figs.items():
        s.figure(png, fname.removesuffix(".png"))
    files["report"] = report.write(out / "report.html")
    return PipelineRun(out, metrics, files["report"], files, res, report, meta=meta)


def _write_landmarks(path: Path, lm: Landmarks) -> Path:
    lines = ["id,x,y,z,cov_xx,cov_xy,cov_xz,cov_yy,cov_yz,cov_zz,sightings,tracks,localised"]
    if len(lm):
        loc = localised(lm)
        for n, i in enumerate(lm.ids):
            p, C = lm.xyz[n], lm.cov[n]  # type: ignore[index]
            vals = [*p, C[0, 0], C[0, 1], C[0, 2], C[1, 1], C[1, 2], C[2, 2]]
            lines.append(
                f"{int(i)},"
                + ",".join(f"{v:.6g}" for v in vals)
                + f",{int(lm.data['sightings'][n])},{int(lm.data['tracks'][n])},{int(loc[n])}"
            )
    return atomic_write_text(path, "\n".join(lines) + "\n")


def _trajectory_figure(log: VisualLog, res: SlamResult) -> bytes:
    fig, ax = new_figure(size=(8.0, 6.5))
    if log.truth_poses is not None:
        ax.plot(
            log.truth_poses[:, 0], log.truth_poses[:, 1], color="tab:green", lw=1.2, label="truth"
        )
    dr = log.dead_reckoning()
    ax.plot(dr[:, 0], dr[:, 1], color="tab:gray", lw=0.8, ls="--", label="dead reckoning")
    p = res.trajectory.poses
    ax.plot(p[:, 0], p[:, 1], color="tab:blue", lw=1.0, label=res.method)
    lm = res.landmarks
    lm = lm[localised(lm)] if len(lm) else lm
    if len(lm):
        xyz = lm.xyz
        ax.scatter(
            xyz[:, 0], xyz[:, 1], s=10, color="tab:red", label="localised landmarks", zorder=3
        )  # type: ignore[index]
        t = np.linspace(0, 2 * np.pi, 40)
        circ = np.stack([np.cos(t), np.sin(t)])
        for n in range(len(lm)):
            C = lm.cov[n][:2, :2]  # type: ignore[index]
            w, V = np.linalg.eigh(C)
            e = V @ (np.sqrt(np.maximum(w, 0))[:, None] * 2.0 * circ)
            ax.plot(xyz[n, 0] + e[0], xyz[n, 1] + e[1], color="tab:red", lw=0.4)  # type: ignore[index]
    if log.truth_landmarks is not None:
        tl = log.truth_landmarks.xyz
        ax.scatter(tl[:, 0], tl[:, 1], s=14, marker="x", color="tab:green", label="true objects")  # type: ignore[index]
    ax.set_aspect("equal")
    ax.legend(loc="best", fontsize=7)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return save_figure(fig)


def _error_figure(log: VisualLog, res: SlamResult) -> bytes:
    fig, ax = new_figure(2, 1, size=(8.0, 5.0))
    t = log.stamp - log.stamp[0]
    sd = np.sqrt(np.trace(res.trajectory.cov[:, :2, :2], axis1=1, axis2=2))  # type: ignore[index]
    ax[0].plot(t, sd, color="tab:orange", lw=0.8, label="reported position sd")
    if log.truth_poses is not None:
        err = np.hypot(*(res.trajectory.poses[:, :2] - log.truth_poses[:, :2]).T)
        ax[0].plot(t, err, color="tab:blue", lw=0.8, label="position error")
        e = res.trajectory.poses - log.truth_poses
        e[:, 2] = wrap_angle(e[:, 2])
        ax[1].semilogy(t, np.maximum(nees(e, res.trajectory.cov), 1e-3), lw=0.6, color="tab:purple")  # type: ignore[arg-type]
        ax[1].axhline(3.0, color="k", lw=0.6, ls="--")
        ax[1].set_ylabel("pose NEES (3 dof)")
    ax[0].set_ylabel("m")
    ax[0].legend(loc="upper left", fontsize=7)
    ax[1].set_xlabel("time [s]")
    return save_figure(fig)
