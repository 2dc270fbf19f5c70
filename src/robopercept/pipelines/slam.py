"""SLAM pipeline: a dataset (MRCLAM, Victoria Park, a simulated run, or a fresh simulated
``office`` run) -> trajectory, map, accuracy against ground truth or GPS, plots and a report."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_json, atomic_write_text, json_safe
from robopercept.core.errors import InvalidInputError
from robopercept.eval.association import association_scores, majority_ids
from robopercept.eval.trajectory import (
    absolute_trajectory_error,
    landmark_rmse,
    mean_nees_interval,
    nees,
    relative_pose_error,
    umeyama,
)
from robopercept.geometry.angles import wrap_angle
from robopercept.io.datasets.mrclam import load_mrclam
from robopercept.io.datasets.simulated import slamlog_from_simulated
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.io.datasets.victoria_park import load_victoria_park
from robopercept.io.tum import write_tum
from robopercept.pipelines._common import (
    PipelineRun,
    Progress,
    run_meta,
    stage_progress,
    staged,
    write_metrics,
)
from robopercept.slam.result import SlamResult
from robopercept.slam.run import METHODS, run_slam
from robopercept.types import Landmarks, Trajectory
from robopercept.viz import Report, new_figure, save_figure

__all__ = ["load_slam_dataset", "run_slam_pipeline", "slam_metrics"]

LOCALIZATION = ("dead-reckoning", "ekf-loc", "mcl")


def load_slam_dataset(path: str | Path, robot: int = 1, topics: str | None = None) -> SlamLog:
    """Recognise and load an MRCLAM folder, the Victoria Park folder, a simulated run or a ROS
    bag (:mod:`robopercept.io.datasets.rosbag_slam`; ``topics`` as ``"odom=/odom,sightings=..."``)."""
    from robopercept.io.rosbag import is_bag

    p = Path(path)
    if not p.exists():
        raise InvalidInputError(f"{p}: no such file or directory")
    if is_bag(p):
        from robopercept.io.datasets.rosbag_slam import SlamTopics, slamlog_from_bag

        return slamlog_from_bag(p, SlamTopics.parse(topics))
    if topics:
        raise InvalidInputError(f"--topics: {p} is not a ROS bag")
    if p.is_dir() and any((p / f).exists() for f in ("Barcodes.dat", "Barcodes.dat.gz")):
        return load_mrclam(p, robot)
    if (p.is_dir() and (p / "victoria_park.txt").exists()) or p.name == "victoria_park.txt":
        return load_victoria_park(p)
    if p.is_dir() and (p / "meta.json").exists():
        return slamlog_from_simulated(p)
    raise InvalidInputError(
        f"{p}: not an MRCLAM folder (Barcodes.dat), the Victoria Park folder (victoria_park.txt), "
        "a robopercept sim run (meta.json) or a ROS bag (.bag, .mcap, .db3 or a folder with "
        "metadata.yaml)"
    )


def gps_rms(
    traj: Trajectory, gps: np.ndarray, antenna: tuple[float, float] = (0.0, 0.0)
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """RMS and median distance (m) of GPS fixes ``(K, 3)`` to the trajectory at the same times,
    after a rigid 2-D alignment; also the aligned positions and the fixes used. ``antenna`` is
    the antenna's position in the robot frame (m, forward / left; Victoria Park's loader puts
    it in ``log.meta["gps_antenna_m"]``)."""
    g = gps[(gps[:, 0] >= traj.stamp[0]) & (gps[:, 0] <= traj.stamp[-1])]
    q = traj.interpolate(g[:, 0]).poses
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    ax, ay = antenna
    p = q[:, :2] + np.column_stack([c * ax - s * ay, s * ax + c * ay])
    R, t, _ = umeyama(p, g[:, 1:])
    e = np.linalg.norm(p @ R.T + t - g[:, 1:], axis=1)
    return float(np.sqrt(np.mean(e**2))), float(np.median(e)), p @ R.T + t, g


def slam_metrics(log: SlamLog, res: SlamResult) -> dict[str, float]:
    """``ate_rmse_m`` (unaligned for localization, SE(2)-aligned for SLAM), RPE over 1 s, the
    landmark RMSE, NEES and the counters."""
    m: dict[str, float] = {"steps": log.steps, "sightings": len(log.meas_id)}
    slam = res.method not in LOCALIZATION
    if log.truth is not None:
        un = absolute_trajectory_error(res.trajectory, log.truth, "none")
        al = absolute_trajectory_error(res.trajectory, log.truth, "rigid")
        m.update(
            ate_rmse_m=al.rmse if slam else un.rmse,
            ate_rmse_unaligned_m=un.rmse,
            ate_rmse_aligned_m=al.rmse,
            ate_max_m=(al if slam else un).max,
            heading_rmse_rad=(al if slam else un).heading_rmse,
        )
        dt = float(np.median(np.diff(log.stamp))) if log.steps > 1 else 1.0
        delta = max(1, round(1.0 / dt)) if dt > 0 else 1
        if log.steps > delta + 1:
            rp = relative_pose_error(res.trajectory, log.truth, delta=delta)
            m.update(rpe_trans_m=rp.trans_rmse, rpe_rot_rad=rp.rot_rmse, rpe_delta_steps=delta)
        dr = absolute_trajectory_error(log.dead_reckoning(), log.truth, "none")
        m["dead_reckoning_ate_rmse_m"] = dr.rmse
        filt = res.filtered or res.trajectory
        if filt.cov is not None:
            n = _step_nees(filt, log.truth)
            lo, hi = mean_nees_interval(3, len(n))
            m.update(nees_mean=float(n.mean()), nees_lo95=lo, nees_hi95=hi)
        if res.filtered is not None:
            m["ate_rmse_filtered_m"] = absolute_trajectory_error(
                res.filtered, log.truth, "rigid" if slam else "none"
            ).rmse
    lm = res.landmarks
    assoc = res.meta.get("association")
    if assoc is not None and np.any(log.meas_id >= 0):
        # unknown association: score the labels against the log's ids, and name each mapped
        # landmark by the true id most of its sightings carry (duplicates left out)
        sc = association_scores(assoc, log.meas_id)
        m.update(
            association_purity=sc.purity,
            association_completeness=sc.completeness,
            landmarks_split=sc.split,
            landmarks_merged=sc.merged,
        )
        ids = majority_ids(lm.ids, assoc, log.meas_id)
        keep = ids >= 0
        lm = Landmarks(ids[keep], xy=lm.xy[keep], cov=None if lm.cov is None else lm.cov[keep])
    if slam and log.landmarks is not None and len(lm):
        r, k, _ = landmark_rmse(lm, log.landmarks)
        m.update(landmark_rmse_m=r, landmarks_matched=k)
    if log.gps is not None and len(log.gps) > 2:
        rms, med, _, _ = gps_rms(res.trajectory, log.gps, log.meta.get("gps_antenna_m", (0, 0)))
        m.update(gps_rms_m=rms, gps_median_m=med, gps_fixes=len(log.gps))
    m["landmarks_mapped"] = len(res.landmarks) if slam else 0
    for k, v in res.counters.items():
        m[f"count_{k}"] = v
    # what the dataset loader dropped or repaired (out-of-order rows, unknown barcodes, ...)
    for k, v in log.counters.items():
        m[f"loader_{k}"] = v
    return m


def _step_nees(filt: Trajectory, truth: Trajectory) -> np.ndarray:
    """Per-step NEES of a filtered SE(2) trajectory against truth at the same stamps."""
    e = filt.poses - truth.poses
    e[:, 2] = wrap_angle(e[:, 2])
    return nees(e, filt.cov)  # type: ignore[arg-type]


def _plots(log: SlamLog, res: SlamResult, section: object) -> None:
    s = section
    slam = res.method not in LOCALIZATION
    est = res.trajectory
    truth = log.truth
    # one alignment for the map plot, the landmarks and the error panel
    a = (
        None
        if truth is None
        else absolute_trajectory_error(res.trajectory, truth, "rigid" if slam else "none")
    )
    if a is not None and slam:
        est = a.aligned
    fig, ax = new_figure(size=(7.5, 6.0))
    dr = log.dead_reckoning()
    ax.plot(dr.xy[:, 0], dr.xy[:, 1], color="0.6", lw=0.8, label="dead reckoning")
    if truth is not None:
        ax.plot(truth.xy[:, 0], truth.xy[:, 1], "k-", lw=1.0, label="ground truth")
    elif log.gps is not None and len(log.gps) > 2:
        _, _, p, g = gps_rms(res.trajectory, log.gps, log.meta.get("gps_antenna_m", (0, 0)))
        ax.plot(g[:, 1], g[:, 2], "k.", ms=1.5, label="GPS")
        est = Trajectory(g[:, 0], np.column_stack([p, np.zeros(len(p))]))
    ax.plot(est.xy[:, 0], est.xy[:, 1], "C0-", lw=1.0, label=res.method)
    if log.landmarks is not None:
        ax.plot(*log.landmarks.pos.T, "k^", ms=6, mfc="none", label="true landmarks")
    if slam and len(res.landmarks) and a is not None and log.landmarks is not None:
        al = a
        lm = res.landmarks.pos @ al.rotation.T + al.translation
        ax.plot(*lm.T, "C3+", ms=7, label="estimated landmarks")
        if res.landmarks.cov is not None:
            t = np.linspace(0, 2 * np.pi, 40)
            for mu, C in zip(lm, res.landmarks.cov, strict=True):
                w, V = np.linalg.eigh(al.rotation @ C @ al.rotation.T)
                e = (V * np.sqrt(np.maximum(w, 0) * 5.991)) @ np.stack([np.cos(t), np.sin(t)])
                ax.plot(mu[0] + e[0], mu[1] + e[1], "C3-", lw=0.6)
    elif slam and len(res.landmarks) and truth is None and log.gps is None:
        ax.plot(*res.landmarks.pos.T, "C3+", ms=5, label="estimated landmarks")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"{log.name}: {res.method}")
    s.figure(
        save_figure(fig), "Trajectory (SLAM: after SE(2) alignment) and map; landmark 95 % ellipses"
    )  # type: ignore[attr-defined]
    if truth is None or a is None:
        return
    fig, axs = new_figure(2, 1, size=(7.5, 4.5))
    d = absolute_trajectory_error(dr, truth, "none")
    axs[0].plot(truth.stamp, d.errors, color="0.6", lw=0.8, label="dead reckoning")
    axs[0].plot(a.aligned.stamp, a.errors, "C0-", lw=0.8, label=res.method)
    if res.trajectory.cov is not None:
        sd = np.sqrt(res.trajectory.cov[:, 0, 0] + res.trajectory.cov[:, 1, 1])
        axs[0].plot(res.trajectory.stamp, 2 * sd, "C1--", lw=0.8, label="2 sigma (filter)")
    axs[0].set_ylabel("position error [m]")
    axs[0].set_yscale("log")
    axs[0].legend(fontsize=7)
    filt = res.filtered or res.trajectory
    if filt.cov is not None:
        n = _step_nees(filt, truth)
        axs[1].plot(filt.stamp, n, "C2-", lw=0.5)
        axs[1].axhline(3.0, color="k", lw=0.8)
        axs[1].set_yscale("log")
        axs[1].set_ylabel("NEES (3 dof)")
    axs[1].set_xlabel("t [s]")
    s.figure(save_figure(fig), "Position error over time and the filter's NEES (expected value 3)")  # type: ignore[attr-defined]


def _landmarks_csv(res: SlamResult) -> str:
    lines = ["id,x,y,var_x,cov_xy,var_y"]
    cov = (
        res.landmarks.cov if res.landmarks.cov is not None else np.zeros((len(res.landmarks), 2, 2))
    )
    for i, p, c in zip(res.landmarks.ids, res.landmarks.pos, cov, strict=True):
        lines.append(f"{i},{p[0]:.6f},{p[1]:.6f},{c[0, 0]:.9g},{c[0, 1]:.9g},{c[1, 1]:.9g}")
    return "\n".join(lines) + "\n"


@staged()
def run_slam_pipeline(
    source: str | Path | None = None,
    *,
    out: str | Path,
    seed: int = 0,
    progress: Progress | None = None,
    method: str = "fastslam2",
    particles: int = 100,
    robot: int = 1,
    steps: int = 1500,
    known_association: bool = True,
    calibrate_noise: bool = False,
    topics: str | None = None,
) -> PipelineRun[SlamResult]:
    """Localize or run SLAM and write ``trajectory.tum``, ``landmarks.csv``, metrics and a report.

    Parameters
    ----------
    source : path, optional
        An MRCLAM folder, the Victoria Park folder, a ``robopercept sim`` run or a ROS bag with
        odometry and landmark sightings; None simulates the ``office`` for ``steps`` steps. ``run.truth`` is the loaded :class:`SlamLog`.
    out : path
        Run directory.
    seed : int
        Seed of the default run and of the particle filters.
    progress : callable, optional
        ``progress(stage, done, total)``, per step.
    method : str
        One of :data:`robopercept.slam.METHODS`.
    particles, robot, steps, known_association
        MCL/FastSLAM particle count, MRCLAM robot number, steps of the default run, and whether
        landmark ids are used (False: maximum-likelihood association).
    calibrate_noise : bool
        First calibrate the noise models on this log (:func:`robopercept.slam.calibrate_noise`:
        against its truth, or a least-squares smoothing where it has none) for ``method``, then
        run with them; writes ``noise.json``. In-sample: to check how the models generalise,
        calibrate on one log and run others with them from Python.
    topics : str, optional
        A bag's topics, ``"odom=/odom,sightings=/landmark_sightings,truth=/ground_truth,
        landmarks=/landmarks"`` (any subset; the rest default).
    """
    dataset = source
    if method not in METHODS:
        raise InvalidInputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if dataset is None and topics:
        raise InvalidInputError("--topics: name the bag to read them from")
    if dataset is None:
        from robopercept.sim.run import SimConfig, simulate

        simulate(
            "office",
            out / "sim",
            steps=steps,
            seed=seed,
            config=SimConfig(image_every=0, pinhole=False),
        )
        log = slamlog_from_simulated(out / "sim")
    else:
        log = load_slam_dataset(dataset, robot, topics)
    models: dict = {}
    noise_stats: dict = {}
    if calibrate_noise:
        from robopercept.slam.noise import calibrate_noise as _calibrate

        if method in ("dead-reckoning", "least-squares"):
            raise InvalidInputError(
                f"--calibrate-noise: calibrates a filter's uncertainty; {method} has none to calibrate"
            )
        ref = log.truth
        if ref is None:
            if progress:
                progress("reference (least squares)", 0, 1)
            ref = run_slam(log, method="least-squares", n_particles=particles, seed=seed)
        if progress:
            progress("calibrating noise", 0, 1)
        cal = _calibrate(log, ref, method=method, n_particles=particles, seed=seed)
        models = {"motion": cal.motion, "sensor": cal.sensor}
        noise_stats = cal.stats
    res = run_slam(
        log,
        method=method,
        n_particles=particles,
        known_association=known_association,
        seed=seed,
        progress=stage_progress(progress, method),
        **models,
    )
    metrics = slam_metrics(log, res)
    if noise_stats:
        metrics.update(
            noise_motion_scale=noise_stats["motion_scale"],
            noise_sensor_scale=noise_stats["sensor_scale"],
            noise_nees_before=(noise_stats["nees_before"] or [float("nan")])[0],
        )
    files = {
        "trajectory": write_tum(out / "trajectory.tum", res.trajectory),
        "landmarks": atomic_write_text(out / "landmarks.csv", _landmarks_csv(res)),
    }
    meta = run_meta(
        "slam",
        dataset=str(dataset) if dataset is not None else "simulated office",
        log=log.name,
        method=method,
        particles=particles,
        known_association=known_association,
        seed=seed,
        loader=log.meta.get("source"),
        landmark_swap_fixed=log.meta.get("landmark_swap_fixed"),
        trajectory=res.meta.get("trajectory", "filtered"),
    )
    if noise_stats:
        import dataclasses

        files["noise"] = atomic_write_json(
            out / "noise.json",
            json_safe(
                {
                    "motion": dataclasses.asdict(models["motion"]),
                    "sensor": dataclasses.asdict(models["sensor"]),
                    "reference": "truth" if log.truth is not None else "least-squares",
                    **noise_stats,
                }
            ),
        )
    files["metrics"] = write_metrics(out / "metrics.json", metrics, meta)
    report = Report("robopercept slam", meta={"dataset": log.name, "method": method, "seed": seed})
    s = report.section(f"SLAM: {method} on {log.name}")
    s.text(
        f"{log.steps} steps, {len(log.meas_id)} sightings. Trajectory: "
        + {
            "path": "the final best particle's path.",
            "smoothed": "batch least squares over the whole log (smoothed).",
        }.get(res.meta.get("trajectory", ""), "filtered estimate.")
    )
    keys = [k for k in metrics if not k.startswith("count_")]
    s.table({k: metrics[k] for k in keys})
    s.table({k[6:]: v for k, v in metrics.items() if k.startswith("count_")})
    _plots(log, res, s)
    path = report.write(out / "report.html")
    files["report"] = path
    return PipelineRun(out, metrics, path, files, res, report, res.status, log, meta)
