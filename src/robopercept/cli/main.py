"""The ``robopercept`` command. Thin wrappers over :mod:`robopercept.pipelines`.

User errors (bad input, unusable data) print one line and exit with status 2; ``--debug`` shows
the traceback instead.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import click

from robopercept.cli._types import Number
from robopercept.core.errors import RoboperceptError

__all__ = ["cli", "main"]

_DEBUG_ENV = "ROBOPERCEPT_DEBUG"
#: rejected inputs printed one per line (a recording can reject hundreds of frames)
MAX_LISTED = 10
F = TypeVar("F", bound=Callable[..., Any])


def _load_camera(path: Path):
    from robopercept.camera import load_camera

    return load_camera(path)


def _bag_images(source: str | None, topic: str | None) -> Any:
    """SOURCE as is, or with --topic the ImageSource of that image topic of the bag SOURCE."""
    if topic is None:
        return source
    from robopercept.errors import InvalidInputError
    from robopercept.io.rosbag import is_bag
    from robopercept.io.video import open_source

    if source is None or not is_bag(source):
        raise InvalidInputError(f"--topic {topic}: SOURCE must be a ROS bag, got {source!r}")
    return open_source(source, topic=topic)


def _echo_metrics(metrics: dict[str, float], keys: tuple[str, ...], quiet: bool) -> None:
    """Print the headline ``keys`` of a run's metrics that it has (not with ``--quiet``)."""
    if not quiet:
        for k in keys:
            if k in metrics:
                click.echo(f"  {k}: {metrics[k]:.4g}")


def _echo_done(out: Path, report: Path, quiet: bool) -> None:
    if not quiet:
        click.echo(f"wrote {out}/")
    click.echo(f"report: {report}")


def run_options(default_out: str) -> Callable[[F], F]:
    """The options every pipeline command takes (DESIGN.md section 6): --out, --seed, --quiet."""

    def deco(f: F) -> F:
        f = click.option("--quiet", is_flag=True, help="No progress bar, only the report path.")(f)
        f = click.option(
            "--seed",
            default=0,
            show_default=True,
            type=Number(int, 0, 2**63 - 1),
            help="Seed of the embedded default input and of any randomness.",
        )(f)
        return click.option(
            "--out",
            default=default_out,
            show_default=True,
            type=click.Path(path_type=Path),
            help="Output directory.",
        )(f)

    return deco


def rerun_option(f: F) -> F:
    """--rerun FILE: the run's results as a Rerun recording."""
    return click.option(
        "--rerun",
        type=click.Path(path_type=Path),
        default=None,
        help="Also write the results as a Rerun recording (.rrd; 'robopercept[viz]').",
    )(f)


def export_options(f: F) -> F:
    """--mcap FILE / --rerun FILE: the run's results (poses, path, landmarks, map, tracks) as an
    MCAP file and / or a Rerun recording."""
    return click.option(
        "--mcap",
        type=click.Path(path_type=Path),
        default=None,
        help="Also write the results as an MCAP file (Foxglove, ROS 2 tools; 'robopercept[ros]').",
    )(rerun_option(f))


def _check_exports(mcap: Path | None, rerun: Path | None) -> None:
    """Before the run, not after its work: the targets are free and the extras installed."""
    from robopercept.core.extras import require
    from robopercept.errors import InvalidInputError

    for flag, target in (("--mcap", mcap), ("--rerun", rerun)):
        if target is not None and target.exists():
            raise InvalidInputError(f"{flag} {target}: exists; choose another file")
    if rerun is not None:
        require("rerun", "viz", "Rerun recordings (--rerun)")


def _export_results(
    out: Path,
    mcap: Path | None,
    rerun: Path | None,
    quiet: bool,
    inputs: Callable[[], dict[str, Any]] | None = None,
) -> None:
    """``inputs()``: the run's frames / scans for the exports (scans: both; frames: Rerun),
    re-read only when an export is asked for."""
    written = []
    given = inputs() if inputs and (mcap or rerun) else {}
    if mcap is not None:
        from robopercept.pipelines.export import export_mcap

        written.append((mcap, export_mcap(out, mcap, scans=given.get("scans"))))
    if rerun is not None:
        from robopercept.pipelines.export_rerun import export_rerun

        written.append((rerun, export_rerun(out, rerun, **given)))
    for target, counts in written if not quiet else ():
        click.echo(f"wrote {target} ({', '.join(f'{v} {k}' for k, v in counts.items())})")


def _laser_inputs(log: Path | None, out: Path, scan_topic: str, odom_topic: str):
    from robopercept.pipelines._common import laser_input

    return lambda: {"scans": laser_input(log, out, scan_topic, odom_topic)}


def laser_topic_options(f: F) -> F:
    """--scan-topic / --odom-topic: where a ROS bag LOG keeps its LaserScan and Odometry."""
    f = click.option(
        "--odom-topic", default="/odom", show_default=True, help="Odometry topic of a ROS bag LOG."
    )(f)
    return click.option(
        "--scan-topic", default="/scan", show_default=True, help="LaserScan topic of a ROS bag LOG."
    )(f)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="robopercept")
@click.option("--debug", is_flag=True, help="Show full tracebacks on errors.")
def cli(debug: bool) -> None:
    """robopercept: robot perception with one API and measured accuracy.

    Every command runs on an embedded default input when given none, writes its outputs to --out
    (metrics.json, PNG plots, report.html and the data files) and takes --seed and --quiet.
    """
    if debug:
        os.environ[_DEBUG_ENV] = "1"


@cli.command()
def info() -> None:
    """Version, platform and which optional extras are importable."""
    import platform

    import cv2
    import numpy as np

    import robopercept
    from robopercept.core.extras import EXTRAS, available

    click.echo(f"robopercept {robopercept.__version__}")
    click.echo(f"python {platform.python_version()} on {platform.system()} {platform.machine()}")
    click.echo(f"numpy {np.__version__}, opencv {cv2.__version__}")
    missing_cv = [
        m for m in ("HOGDescriptor", "bgsegm", "omnidir", "ximgproc") if not hasattr(cv2, m)
    ]
    click.echo(
        "opencv contrib modules: "
        + (
            "ok"
            if not missing_cv
            else f"MISSING {', '.join(missing_cv)} (is opencv-python installed over opencv-contrib?)"
        )
    )
    click.echo("extras:")
    for extra, mods in EXTRAS.items():
        have = [m for m in mods if available(m)]
        state = (
            "installed"
            if len(have) == len(mods)
            else ("partial: " + ", ".join(have) if have else "not installed")
        )
        click.echo(f"  [{extra}] {', '.join(mods)}: {state}")


def _parse_board(_ctx: click.Context, _param: click.Parameter, value: str) -> tuple[int, int]:
    from robopercept.calib import parse_board

    try:
        return parse_board(value)
    except RoboperceptError as exc:
        raise click.BadParameter(str(exc)) from None


@cli.command()
@click.argument("images", nargs=-1, type=click.Path(path_type=Path))
@click.option(
    "--board",
    default="9x6",
    show_default=True,
    callback=_parse_board,
    help="Inner corners COLSxROWS.",
)
@click.option(
    "--square",
    default=0.025,
    show_default=True,
    type=Number(float, 0, low_open=True),
    help="Square size in m.",
)
@click.option(
    "--views",
    default=20,
    show_default=True,
    type=Number(int, 3, 1000),
    help="Rendered views when no IMAGES are given.",
)
@click.option(
    "--model",
    type=click.Choice(["pinhole", "fisheye"]),
    default="pinhole",
    show_default=True,
    help="Camera model: pinhole (Brown-Conrady) or fisheye (Kannala-Brandt equidistant).",
)
@click.option(
    "--topic", default=None, help="Image topic when IMAGES is a ROS bag (.bag, .mcap, .db3)."
)
@click.option(
    "--max-frames",
    default=600,
    show_default=True,
    type=Number(int, 1),
    help="Frames of a video or bag scanned for the board (evenly strided).",
)
@click.option(
    "--max-views",
    default=40,
    show_default=True,
    type=Number(int, 3),
    help="Most different board views of a video or bag used.",
)
@run_options("out/calibrate")
def calibrate(
    images: tuple[Path, ...],
    board: tuple[int, int],
    square: float,
    views: int,
    model: str,
    topic: str | None,
    max_frames: int,
    max_views: int,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Calibrate a camera from chessboard IMAGES (files or directories), a video or a ROS bag.

    Of a video or bag, --max-frames frames are scanned and the --max-views most different board
    views used. Without IMAGES, renders VIEWS synthetic boards with known truth and reports the
    errors. Writes camera.yaml (ROS camera_info), metrics.json, plots and report.html to --out.
    """
    from robopercept.cli._progress import progress_bar
    from robopercept.errors import InvalidInputError
    from robopercept.pipelines.calibration import run_calibration

    if topic is not None and len(images) != 1:
        raise InvalidInputError(f"--topic {topic}: give one ROS bag, got {len(images)} inputs")
    source = _bag_images(str(images[0]), topic) if topic is not None else list(images) or None
    with progress_bar(quiet) as update:
        run = run_calibration(
            source,
            out=out,
            seed=seed,
            progress=update,
            board=board,
            square=square,
            n_views=views,
            model=model,
            max_frames=max_frames,
            max_views=max_views,
        )
    r = run.result
    if not quiet:
        click.echo(
            f"RMS {r.rms_px:.3f} px, fx {r.camera.fx:.2f}, fy {r.camera.fy:.2f}, cx {r.camera.cx:.2f}, cy {r.camera.cy:.2f}; "
            f"{len(r.used)} views used, {len(r.rejected)} rejected"
        )
        for name, reason in r.rejected[:MAX_LISTED]:
            click.echo(f"  rejected {name}: {reason}")
        if len(r.rejected) > MAX_LISTED:
            click.echo(f"  ... and {len(r.rejected) - MAX_LISTED} more (metrics.json lists all)")
        if not r.ok:
            click.echo(f"warning: {r.reason}", err=True)
    _echo_done(out, run.report_path, quiet)


@cli.command()
@click.argument("scenario", default="office")
@click.option(
    "--steps",
    default=300,
    show_default=True,
    type=Number(int, 1, 1_000_000),
    help="Time steps (at --rate Hz).",
)
@click.option(
    "--rate",
    default=10.0,
    show_default=True,
    type=Number(float, 0.001, 1000),  # 1e-300 Hz gave 300-digit stamps (reliability D16)
    help="Step rate in Hz.",
)
@click.option(
    "--image-every",
    default=20,
    show_default=True,
    type=Number(int, 0),
    help="Write panorama/donut/pinhole images every N steps (0: none).",
)
@click.option("--no-pinhole", is_flag=True, help="Skip the (slower) pinhole frames.")
@run_options("out/sim")
def sim(
    scenario: str,
    steps: int,
    rate: float,
    image_every: int,
    no_pinhole: bool,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Simulate SCENARIO (office, store, facade or a world YAML file) and write a dataset with
    ground truth: groundtruth.tum, odometry.csv, landmarks.csv, measurements.csv, scans.npz,
    panoramas.npz, images/, camera.yaml and meta.json.
    """
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.simulation import run_simulation
    from robopercept.sim.run import SimConfig

    cfg = SimConfig(rate=rate, image_every=image_every, pinhole=not no_pinhole)
    with progress_bar(quiet) as update:
        run = run_simulation(scenario, out=out, seed=seed, progress=update, steps=steps, config=cfg)
    if not quiet:
        for k, v in run.metrics.items():
            click.echo(f"  {k}: {v:.4g}")
    _echo_done(out, run.report_path, quiet)


@cli.command()
@click.argument("source", required=False, type=click.Path(path_type=Path))
@click.option(
    "--detector",
    default="blobs",
    show_default=True,
    help="det (the sequence's det/det.txt), a det.txt-format FILE, gt-noise (ground truth with errors), blobs, hog, haar or onnx:MODEL.onnx.",
)
@click.option(
    "--miss",
    default=0.05,
    show_default=True,
    type=Number(float, 0, 1),
    help="gt-noise: fraction of missed boxes.",
)
@click.option(
    "--jitter",
    default=2.0,
    show_default=True,
    type=Number(float, 0, 1000),
    help="gt-noise: box corner jitter in px.",
)
@click.option(
    "--fp",
    "false_positives",
    default=2.0,
    show_default=True,
    type=Number(float, 0, 1000),
    help="gt-noise: false positives per frame.",
)
@click.option(
    "--frame-every",
    default=25,
    show_default=True,
    type=Number(int, 0),
    help="Write an annotated frame every N frames (0: none).",
)
@click.option(
    "--score-scale",
    type=click.Choice(["quantile", "probability"]),
    default="quantile",
    show_default=True,
    help="Score thresholds apply to the score's rank among the detector's scores (quantile: "
    "any score scale) or to the score itself (probability: calibrated scores in [0, 1]).",
)
@click.option(
    "--topic", default=None, help="Image topic when SOURCE is a ROS bag (.bag, .mcap, .db3)."
)
@export_options
@run_options("out/track")
def track(
    source: Path | None,
    detector: str,
    miss: float,
    jitter: float,
    false_positives: float,
    frame_every: int,
    score_scale: str,
    topic: str | None,
    mcap: Path | None,
    rerun: Path | None,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Track objects in SOURCE: a video, an image folder, a ROS bag (--topic) or a MOTChallenge
    sequence folder (img1/, gt/gt.txt, det/det.txt, seqinfo.ini). Without SOURCE: a simulated sequence of
    coloured objects that cross and occlude each other, with ground truth. Writes tracks.txt
    (MOTChallenge), landmarks.csv, frames/, metrics.json (mota, idf1, hota, ...) and report.html.
    """
    _check_exports(mcap, rerun)
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.tracking import run_tracking
    from robopercept.track.mot import TrackerConfig

    with progress_bar(quiet) as update:
        run = run_tracking(
            source,
            out=out,
            seed=seed,
            progress=update,
            detector=detector,
            miss=miss,
            jitter=jitter,
            false_positives=false_positives,
            frame_every=frame_every,
            config=TrackerConfig(score_scale=score_scale),
            topic=topic,
        )
    _echo_metrics(run.metrics, ("mota", "idf1", "hota", "id_switches", "tracks"), quiet)

    def frames() -> dict[str, Any]:
        from robopercept.io.video import open_source
        from robopercept.pipelines.tracking import crossing_source

        return {
            "frames": crossing_source(seed) if source is None else open_source(source, topic=topic)
        }

    _export_results(out, mcap, rerun, quiet, frames)
    _echo_done(out, run.report_path, quiet)


@cli.command()
@click.argument("source", required=False)
@click.option(
    "--distance",
    type=Number(float, 0, low_open=True),
    default=None,
    help="Distance to the facade in m for real sources (metric areas).",
)
@click.option(
    "--camera",
    "camera_file",
    type=click.Path(path_type=Path),
    default=None,
    help="camera.yaml of a real source.",
)
@click.option(
    "--frames",
    default=40,
    show_default=True,
    type=Number(int, 1, 100_000),
    help="Frames of the simulated fly-by.",
)
@click.option(
    "--person",
    default="auto",
    show_default=True,
    help="Person detector: auto (blazepose-squares with the [dnn] extra, else hog), blazepose, "
    "blazepose-squares, hog, haar, haar-upperbody, onnx:MODEL.onnx or none.",
)
@click.option(
    "--person-threshold",
    default=0.6,
    show_default=True,
    type=Number(float),
    help="Minimum person score for the proceed signal.",
)
@click.option(
    "--k",
    "k_consecutive",
    default=3,
    show_default=True,
    type=Number(int, 1),
    help="Consecutive frames with a person before proceed.",
)
@click.option(
    "--references",
    default=2,
    show_default=True,
    type=Number(int, 1, 100),
    help="Reference images for the reference-scale area mode.",
)
@click.option(
    "--labels",
    type=click.Path(exists=True, path_type=Path),
    default=None,
    help="Score against labels: a COCO .json, or a folder of CMP .xml / YOLO .txt files.",
)
@click.option(
    "--topic",
    default=None,
    help="Image topic when SOURCE is a ROS bag with several (.bag, .mcap, .db3 or bag folder).",
)
@run_options("out/drone")
def drone(
    source: str | None,
    distance: float | None,
    camera_file: Path | None,
    frames: int,
    person: str,
    person_threshold: float,
    k_consecutive: int,
    references: int,
    labels: Path | None,
    topic: str | None,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Windows (centre, polygon, metric area, distance) and people with a proceed signal, in
    SOURCE (a video, an image folder, a ROS bag or a camera index; default: a rendered facade
    fly-by with ground truth). Writes detections.jsonl, frames/, metrics.json and report.html.
    """
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.drone import run_drone

    with progress_bar(quiet) as update:
        run = run_drone(
            _bag_images(source, topic),
            out=out,
            seed=seed,
            progress=update,
            n_frames=frames,
            person=person,
            person_threshold=person_threshold,
            k_consecutive=k_consecutive,
            reference_images=references,
            camera=None if camera_file is None else _load_camera(camera_file),
            distance=distance,
            labels=labels,
        )
    _echo_metrics(
        run.metrics,
        (
            "labelled_frames",
            "window_recall",
            "window_precision",
            "person_recall",
            "person_precision",
            "person_frame_recall",
            "area_err_median_pct",
            "area_err_reference_median_pct",
            "proceed",
        ),
        quiet,
    )
    _echo_done(out, run.report_path, quiet)


@cli.command(name="range")
@click.argument("run", required=False, type=click.Path(path_type=Path))
@click.option(
    "--train",
    "train_run",
    type=click.Path(path_type=Path),
    default=None,
    help="Training run (robopercept sim output); default: simulated office.",
)
@click.option(
    "--features",
    default="feature,pca,lda",
    show_default=True,
    help="Comma-separated: feature, pca, lda.",
)
@click.option(
    "--gbp/--no-gbp",
    default=True,
    show_default=True,
    help="Also run each model with GP smoothing over bearing.",
)
@click.option(
    "--topic",
    "image_topic",
    default=None,
    help="Panorama topic of ROS bag RUN / --train (default: the bag's only image topic).",
)
@click.option(
    "--omni",
    is_flag=True,
    help="The bag's images are raw omnidirectional (donut) images: unwarp them (ring found "
    "in the first frame, forward up).",
)
@laser_topic_options
@rerun_option
@run_options("out/range")
def range_cmd(
    run: Path | None,
    train_run: Path | None,
    features: str,
    gbp: bool,
    image_topic: str | None,
    omni: bool,
    scan_topic: str,
    odom_topic: str,
    rerun: Path | None,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Predict range scans with uncertainty from single panoramas (GP on visual features) and
    build reflection maps. RUN: a test run from robopercept sim or a ROS bag of 360-degree
    panoramas, laser scans (the true ranges) and odometry (default: the simulated office with
    moved furniture and other lighting). --rerun: the best model's scans with their 2-sigma
    bands and the true ranges as a Rerun recording.
    """
    _check_exports(None, rerun)
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.ranging import run_ranging

    feats = tuple(f.strip() for f in features.split(",") if f.strip())
    with progress_bar(quiet) as update:
        res = run_ranging(
            run,
            out=out,
            seed=seed,
            progress=update,
            train_run=train_run,
            features=feats,
            gbp=gbp,
            image_topic=image_topic,
            scan_topic=scan_topic,
            odom_topic=odom_topic,
            omni=omni,
        )
    if not quiet:
        for k, v in res.metrics.items():
            if k.endswith(("rmse_m", "coverage95")) or k.startswith("map_occupied"):
                click.echo(f"  {k}: {v:.4g}")
    _export_results(out, None, rerun, quiet)
    _echo_done(out, res.report_path, quiet)


@cli.command()
@click.argument("dataset", required=False, type=click.Path(exists=True, path_type=Path))
@click.option(
    "--method",
    type=click.Choice(
        ["dead-reckoning", "ekf-loc", "mcl", "ekf-slam", "fastslam1", "fastslam2", "least-squares"]
    ),
    default="fastslam2",
    show_default=True,
)
@click.option(
    "--particles",
    type=Number(int, 1, 1_000_000),
    default=100,
    show_default=True,
    help="MCL / FastSLAM particles.",
)
@click.option(
    "--robot", type=Number(int, 1), default=1, show_default=True, help="MRCLAM robot number."
)
@click.option(
    "--steps",
    type=Number(int, 10, 1_000_000),
    default=1500,
    show_default=True,
    help="Steps of the default simulated run.",
)
@click.option(
    "--unknown-association",
    is_flag=True,
    help="Ignore landmark ids (FastSLAM: maximum-likelihood association).",
)
@click.option(
    "--calibrate-noise",
    is_flag=True,
    help="Calibrate the noise models on this log first (vs its truth, else least squares); writes noise.json.",
)
@click.option(
    "--topics",
    default=None,
    help="ROS bag DATASET's topics as KEY=TOPIC,... with KEY odom, sightings, truth, landmarks "
    "(default odom=/odom,sightings=/landmark_sightings,truth=/ground_truth,landmarks=/landmarks).",
)
@export_options
@run_options("out/slam")
def slam(
    dataset: Path | None,
    method: str,
    particles: int,
    robot: int,
    steps: int,
    unknown_association: bool,
    calibrate_noise: bool,
    topics: str | None,
    mcap: Path | None,
    rerun: Path | None,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Localize or run SLAM on DATASET: an MRCLAM folder, the Victoria Park folder, a
    robopercept sim run or a ROS bag with odometry and landmark sightings (--topics; default: a
    freshly simulated office run). Writes trajectory.tum, landmarks.csv, metrics.json, plots
    and report.html.
    """
    _check_exports(mcap, rerun)
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.slam import run_slam_pipeline

    with progress_bar(quiet) as update:
        res = run_slam_pipeline(
            dataset,
            out=out,
            seed=seed,
            progress=update,
            method=method,
            particles=particles,
            robot=robot,
            steps=steps,
            known_association=not unknown_association,
            calibrate_noise=calibrate_noise,
            topics=topics,
        )
    _echo_metrics(
        res.metrics,
        (
            "ate_rmse_m",
            "landmark_rmse_m",
            "gps_rms_m",
            "nees_mean",
            "noise_nees_before",
            "landmarks_mapped",
        ),
        quiet,
    )
    _export_results(out, mcap, rerun, quiet)
    _echo_done(out, res.report_path, quiet)


@cli.command()
@click.argument("source", nargs=-1, type=click.Path(path_type=Path))
@click.option("--ble", "ble_address", default=None, help="Read a live BLE sensor at this address.")
@click.option(
    "--serial", "serial_port", default=None, help="Read a live sensor on this serial port."
)
@click.option(
    "--rate",
    default=None,
    type=Number(float, 1, 10000),
    help="Sensor rate in Hz (default: a recording's or bag's stamps, else 100).",
)
@click.option(
    "--threshold",
    default=None,
    type=Number(float, 0, None, low_open=True),
    help="Abort threshold in N (default: learnt from simulated pushes).",
)
@click.option(
    "--part",
    default="FMAMSDXX005WC2C3",
    show_default=True,
    help="FMA part number (sets the transfer function).",
)
@click.option(
    "--fields",
    default="stamp_ms,count",
    show_default=True,
    help="Serial line fields: stamp_ms, stamp_s, seq, count, status, newtons, frame_hex.",
)
@click.option("--baud", default=115200, show_default=True, type=Number(int, 1, None))
@click.option(
    "--speed",
    default=None,
    type=Number(float, 0, None, low_open=True),
    help="Replay a recording at this multiple of real time (default: at once).",
)
@click.option(
    "--duration",
    default=None,
    type=Number(float, 0, None, low_open=True),
    help="Stop a live stream after this many s.",
)
@click.option(
    "--transport",
    type=click.Choice(["ble", "replay"]),
    default="ble",
    show_default=True,
    help="How the simulated default reaches the monitor (virtual BLE sensor or replay).",
)
@click.option(
    "--topic",
    default=None,
    help="WrenchStamped topic when SOURCE is a ROS bag (needed when it has several).",
)
@click.option(
    "--axis",
    type=click.Choice(["norm", "x", "y", "z"]),
    default="norm",
    show_default=True,
    help="Push force of a bag's wrench: the force vector's length or one component.",
)
@click.option(
    "--no-tare",
    is_flag=True,
    help="Use counts / a bag's forces as they are (default: tare on the first 10 readings).",
)
@run_options("out/force")
def force(
    source: tuple[Path, ...],
    ble_address: str | None,
    serial_port: str | None,
    rate: float | None,
    threshold: float | None,
    part: str,
    fields: str,
    baud: int,
    speed: float | None,
    duration: float | None,
    transport: str,
    topic: str | None,
    axis: str,
    no_tare: bool,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Force sensing: FMA readings -> contacts, abort decisions, free vs stuck pushes.

    SOURCE: a force.csv recording, a ROS bag with a WrenchStamped topic, MIT push .h5 files or
    a folder of them; or --ble ADDRESS / --serial PORT for a live sensor. Default: simulated
    Jenga pushes streamed through the virtual BLE sensor.
    """
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.force import run_force

    with progress_bar(quiet) as update:
        res = run_force(
            list(source) or None,
            out=out,
            seed=seed,
            progress=update,
            ble=ble_address,
            serial=serial_port,
            rate=rate,
            threshold=threshold,
            part=part,
            fields=tuple(f.strip() for f in fields.split(",") if f.strip()),
            baudrate=baud,
            speed=speed,
            duration=duration,
            transport=transport,
            topic=topic,
            axis=axis,
            tare=not no_tare,
        )
    if not quiet:
        for k, v in res.metrics.items():
            if k.startswith(("balanced_accuracy", "threshold", "onset_abs", "stream_dropped")):
                click.echo(f"  {k}: {v:.4g}")
    _echo_done(out, res.report_path, quiet)


@cli.command(name="map")
@click.argument("log", required=False, type=click.Path(path_type=Path))
@click.option(
    "--method",
    type=click.Choice(["graph", "rbpf", "scan-matching", "given-poses"]),
    default="graph",
    show_default=True,
    help="Pose-graph SLAM with loop closure, a grid RBPF (GMapping-style), scan matching alone, "
    "or the log's own poses.",
)
@click.option(
    "--relations",
    type=click.Path(path_type=Path),
    default=None,
    help="SLAM-benchmark relations to score against (default: a .relations file beside LOG).",
)
@click.option(
    "--resolution",
    default=0.05,
    show_default=True,
    type=Number(float, 0.005, 1.0),
    help="Map cell size in m.",
)
@click.option(
    "--beam-range",
    default=20.0,
    show_default=True,
    type=Number(float, 0.1, 1000.0),
    help="Beams are used up to this length in m (no-return beams clear that far; further walls "
    "are not marked); ~50 for long corridors.",
)
@click.option(
    "--steps",
    default=900,
    show_default=True,
    type=Number(int, 10, 100_000),
    help="Steps of the simulated default run.",
)
@laser_topic_options
@export_options
@run_options("out/map")
def map_cmd(
    log: Path | None,
    method: str,
    relations: Path | None,
    resolution: float,
    beam_range: float,
    steps: int,
    scan_topic: str,
    odom_topic: str,
    mcap: Path | None,
    rerun: Path | None,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Laser mapping and SLAM: an occupancy map (map.pgm/map.yaml), the trajectory and the pose
    graph from a CARMEN log (FLASER/ROBOTLASER1 + ODOM, plain or gzip) or a ROS bag (LaserScan +
    Odometry topics). LOG: default a simulated office laser run.
    """
    _check_exports(mcap, rerun)
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.mapping import run_mapping

    with progress_bar(quiet) as update:
        res = run_mapping(
            log,
            out=out,
            seed=seed,
            progress=update,
            method=method,
            relations=relations,
            resolution=resolution,
            beam_range=beam_range,
            steps=steps,
            scan_topic=scan_topic,
            odom_topic=odom_topic,
        )
    if not quiet:
        for k, v in res.metrics.items():
            if k.startswith(
                (
                    "relation_trans_mean",
                    "relation_rot_mean",
                    "ate_",
                    "map_occupied_f1",
                    "loop_closures",
                )
            ):
                click.echo(f"  {k}: {v:.4g}")
    _export_results(out, mcap, rerun, quiet, _laser_inputs(log, out, scan_topic, odom_topic))
    _echo_done(out, res.report_path, quiet)


def _parse_aspect(text: str) -> tuple[float, float] | None:
    """``--aspect LO,HI`` or ``none``."""
    if text.strip().lower() == "none":
        return None
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(
            f"expected LO,HI or none, got {text!r}", param_hint="--aspect"
        ) from None
    if not (0 < lo < hi < float("inf")):
        raise click.BadParameter(f"expected 0 < LO < HI, got {text!r}", param_hint="--aspect")
    return lo, hi


@cli.command(name="localize")
@click.argument("log", required=False, type=click.Path(path_type=Path))
@click.option(
    "--camera",
    "camera",
    type=click.Path(path_type=Path),
    default=None,
    help="camera.yaml of the frames: LOG is then a folder of images or a video, localized with "
    "visual SLAM (needs --odometry).",
)
@click.option(
    "--odometry",
    type=click.Path(path_type=Path),
    default=None,
    help="Visual: odometry.csv (rot1,trans,rot2 per frame after the first).",
)
@click.option(
    "--method",
    type=click.Choice(["ekf-slam", "fastslam2"]),
    default="ekf-slam",
    show_default=True,
    help="Visual: the SLAM estimator.",
)
@click.option(
    "--camera-height",
    default=0.75,
    show_default=True,
    type=Number(float, 0.0, 100.0),
    help="Visual: height of the forward-looking, level camera (m).",
)
@click.option(
    "--miss-rate",
    default=0.0,
    show_default=True,
    type=Number(float, 0.0, 0.99),
    help="Visual: fraction of detections dropped (robustness tests).",
)
@click.option(
    "--switch-rate",
    default=0.0,
    show_default=True,
    type=Number(float, 0.0, 0.99),
    help="Visual: fraction of tracks given an identity switch (robustness tests).",
)
@click.option(
    "--aspect",
    default="6,9",
    show_default=True,
    metavar="LO,HI|none",
    help="Visual: box height/width range of a usable observation (the posts: 7.5); none: all.",
)
@click.option(
    "--laser",
    is_flag=True,
    help="With no LOG: the simulated laser run (MCL) instead of the visual fly-through.",
)
@click.option(
    "--map",
    "map_path",
    type=click.Path(path_type=Path),
    default=None,
    help="The occupancy map (a ROS map_server map.yaml, as `robopercept map` writes); needed "
    "with LOG.",
)
@click.option(
    "--global",
    "global_localization",
    is_flag=True,
    help="Global localization: start from a uniform prior over the map's free space.",
)
@click.option(
    "--initial",
    default=None,
    metavar="X,Y,THETA",
    help="Start pose in the map frame (m, m, rad); default the reference pose of the first "
    "scan --reference holds (the run starts there), else the log's first pose.",
)
@click.option(
    "--reference",
    type=click.Path(path_type=Path),
    default=None,
    help="A log with the reference poses of the same scans (e.g. the corrected log) to score "
    "errors and NEES against; visual: a TUM file of the frames' true poses.",
)
@click.option(
    "--model",
    type=click.Choice(["likelihood-field", "beam"]),
    default="likelihood-field",
    show_default=True,
    help="MCL sensor model.",
)
@click.option(
    "--particles",
    default=1000,
    show_default=True,
    type=Number(int, 1, 1_000_000),
    help="Least particle count of KLD-sampling while tracking.",
)
@click.option(
    "--proposal",
    type=click.Choice(["odometry", "scan-matched"]),
    default="odometry",
    show_default=True,
    help="Tracking's motion increments: odometry, or odometry corrected by matching each scan "
    "in the map (slower; survives odometry faults).",
)
@click.option(
    "--max-beam-range",
    default=30.0,
    show_default=True,
    type=Number(float, 0.5, 1000.0),
    help="Longer readings are not scored (m).",
)
@click.option(
    "--steps",
    default=900,
    show_default=True,
    type=Number(int, 10, 100_000),
    help="Steps of the simulated default run.",
)
@click.option(
    "--topic",
    "image_topic",
    default=None,
    help="Image topic of a ROS bag LOG (default: its only one); the bag's CameraInfo and "
    "--odom-topic Odometry stand in for --camera / --odometry.",
)
@laser_topic_options
@export_options
@run_options("out/localize")
def localize_cmd(
    log: Path | None,
    map_path: Path | None,
    global_localization: bool,
    initial: str | None,
    reference: Path | None,
    model: str,
    particles: int,
    proposal: str,
    max_beam_range: float,
    steps: int,
    camera: Path | None,
    odometry: Path | None,
    method: str,
    camera_height: float,
    miss_rate: float,
    switch_rate: float,
    aspect: str,
    laser: bool,
    image_topic: str | None,
    scan_topic: str,
    odom_topic: str,
    mcap: Path | None,
    rerun: Path | None,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Localize a robot: a CARMEN laser log or a ROS bag on an occupancy map (--map: Monte Carlo
    localization, likelihood-field or beam model, KLD-sampling, augmented MCL), or camera frames
    with odometry (--camera, --odometry, or a bag's images, CameraInfo and Odometry: objects
    detected and tracked, their box centres as landmark observations, EKF-SLAM or FastSLAM
    2.0). LOG: default the simulated visual fly-through of the office (--laser: a simulated
    laser run on the map of its true poses).
    """
    _check_exports(mcap, rerun)
    from robopercept.cli._progress import progress_bar

    visual = camera is not None or odometry is not None or (log is None and not laser)
    if not visual and log is not None and map_path is None and not laser:
        from robopercept.io.rosbag import bag_topics, is_bag

        visual = is_bag(log) and any(
            m.endswith(("/Image", "/CompressedImage")) for m, _ in bag_topics(log).values()
        )
    if visual:
        from robopercept.pipelines.visual_localization import run_visual_localization

        with progress_bar(quiet) as update:
            lo_hi = _parse_aspect(aspect)
            vres = run_visual_localization(
                log,
                out=out,
                seed=seed,
                progress=update,
                camera=camera,
                odometry=odometry,
                reference=reference,
                method=method,
                camera_height=camera_height,
                miss_rate=miss_rate,
                switch_rate=switch_rate,
                aspect=lo_hi,
                topic=image_topic,
                odom_topic=odom_topic,
            )
        _echo_metrics(
            vres.metrics,
            ("ate_m", "ate_dead_reckoning_m", "nees_mean", "landmarks", "merged", "split"),
            quiet,
        )

        def frames() -> dict[str, Any]:  # the default fly-through is rendered, not on disk
            from robopercept.io.video import open_source

            return {} if log is None else {"frames": open_source(log, topic=image_topic)}

        _export_results(out, mcap, rerun, quiet, frames)
        _echo_done(out, vres.report_path, quiet)
        return
    from robopercept.pipelines.localization import run_localization

    with progress_bar(quiet) as update:
        res = run_localization(
            log,
            out=out,
            seed=seed,
            progress=update,
            map_path=map_path,
            global_localization=global_localization,
            initial=initial,
            reference=reference,
            model=model,
            particles=particles,
            proposal=proposal,
            max_beam_range=max_beam_range,
            steps=steps,
            scan_topic=scan_topic,
            odom_topic=odom_topic,
        )
    if not quiet:
        for k, v in res.metrics.items():
            if k.startswith(
                ("position_rmse", "heading_rmse", "converged", "nees_median", "particles_mean")
            ):
                click.echo(f"  {k}: {v:.4g}")
    _export_results(out, mcap, rerun, quiet, _laser_inputs(log, out, scan_topic, odom_topic))
    _echo_done(out, res.report_path, quiet)


@cli.command(name="shop")
@click.argument("world", required=False, type=click.Path(path_type=Path))
@click.option(
    "--list",
    "items",
    default=None,
    metavar="ITEMS",
    help="Comma-separated products to collect (red, green, ..., red-2); default every product.",
)
@click.option(
    "--planner",
    type=click.Choice(["astar", "rrt", "rrt-connect", "rrtstar"]),
    default="astar",
    show_default=True,
    help="Base path planner (smoothed: shortcutting + arcs).",
)
@click.option(
    "--mapping",
    type=click.Choice(["given", "explore"]),
    default="given",
    show_default=True,
    help="Mapping tier: the world's map is given, or explored first (frontiers + online mapping).",
)
@click.option(
    "--grasp-tolerance",
    default=0.05,
    show_default=True,
    type=Number(float, 0.001, 1.0),
    help="A grasp counts when the tool ends this close to the true grasp point (m).",
)
@click.option(
    "--vision",
    type=click.Choice(["camera", "map"]),
    default="camera",
    show_default=True,
    help="Grasp point from the robot's RGB-D shelf camera (classifier + blobs + depth) or the map.",
)
@click.option(
    "--lighting",
    default=1.0,
    show_default=True,
    type=Number(float, 0.0, 10.0, low_open=True),
    help="Multiplier of the store's lights for the camera (0.2: the darkest tested level).",
)
@run_options("out/shop")
def shop_cmd(
    world: Path | None,
    items: str | None,
    planner: str,
    mapping: str,
    grasp_tolerance: float,
    vision: str,
    lighting: float,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """The course's grocery-shopper robot, closed loop in a simulated store: tour order, A* or
    RRT paths, pure pursuit, MCL from odometry + laser, the shelf camera's product detection and
    3-D localization, arm IK and joint-space RRT around the shelves. WORLD: default the packaged
    store (11 products).
    """
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.shop import run_shop

    with progress_bar(quiet) as update:
        res = run_shop(
            world,
            out=out,
            seed=seed,
            progress=update,
            items=items,
            planner=planner,
            grasp_tolerance=grasp_tolerance,
            mapping=mapping,
            vision=vision,
            lighting=lighting,
        )
    _echo_metrics(
        res.metrics,
        (
            "items_collected",
            "items_requested",
            "base_collisions",
            "arm_collisions",
            "localization_ate_m",
            "arm_reach_error_max_m",
            "map_coverage",
            "map_occupied_f1",
        ),
        quiet,
    )
    _echo_done(out, res.report_path, quiet)


@cli.command(name="recognize")
@click.argument("world", required=False, type=click.Path(path_type=Path))
@click.option(
    "--train",
    default=20,
    show_default=True,
    type=Number(int, 1, 10000),
    help="Rendered training views per lighting level.",
)
@click.option(
    "--test",
    default=40,
    show_default=True,
    type=Number(int, 1, 10000),
    help="Rendered test views per lighting level (other poses).",
)
@click.option(
    "--classifiers",
    default="hsv,logreg,svm,knn,kmeans",
    show_default=True,
    metavar="NAMES",
    help="Comma-separated: hsv (HSV thresholds), logreg, svm, knn, kmeans (scikit-learn).",
)
@run_options("out/recognize")
def recognize_cmd(
    world: Path | None, train: int, test: int, classifiers: str, out: Path, seed: int, quiet: bool
) -> None:
    """Product recognition in the store under its lighting levels (the course robot's vision
    tier): HSV thresholds vs scikit-learn pixel classifiers, blob detection, precision/recall
    per product, 3-D localization of each product's front face. WORLD: default the store.
    """
    import numpy as np

    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.recognition import run_recognition

    with progress_bar(quiet) as update:
        res = run_recognition(
            world,
            out=out,
            seed=seed,
            progress=update,
            train=train,
            test=test,
            classifiers=classifiers,
        )
    if not quiet:
        for name in res.result.classifiers:
            lv = res.result.levels[-1]
            cc = res.result.counts[(name, lv)]
            click.echo(
                f"  {name}: darkest light ({lv:g}) min precision {np.nanmin(cc.precision):.3f}, "
                f"min recall {np.nanmin(cc.recall):.3f}"
            )
        click.echo(f"  located (depth) median: {res.metrics['located_depth_median_m']:.3f} m")
    _echo_done(out, res.report_path, quiet)


def _target(value: str | None) -> tuple[int, int] | None:
    if value is None:
        return None
    try:
        lv, sl = (int(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected LEVEL,SLOT (e.g. 7,1), got {value!r}") from None
    return lv, sl


@cli.command(name="jenga")
@click.argument("source", required=False)
@click.option(
    "--camera",
    "camera_file",
    type=click.Path(path_type=Path),
    default=None,
    help="camera.yaml of a real source (required for one: the tower's pose is metric).",
)
@click.option(
    "--target",
    default=None,
    metavar="LEVEL,SLOT",
    help="Target block: level from 1 at the bottom, slot 0-2; written as tower.cao.",
)
@click.option(
    "--detector",
    default="jenga-blocks",
    show_default=True,
    help="Instance segmenter: a bundled model name or an ONNX path.",
)
@click.option(
    "--frames",
    default=None,
    type=Number(int, 1, 10_000),
    help="Rendered towers of the default source (default 3), or with --track the frames of "
    "the rendered approach (default 40).",
)
@click.option(
    "--levels",
    default=None,
    type=Number(int, 1, 100),
    help="The tower's number of levels, when known.",
)
@click.option(
    "--track",
    is_flag=True,
    help="Fit the tower on the first frame, then track the target block through the rest "
    "(default source: a rendered approach to the pre-push pose, with truth).",
)
@click.option(
    "--topic",
    default=None,
    help="Image topic when SOURCE is a ROS bag with several (.bag, .mcap, .db3 or bag folder).",
)
@run_options("out/jenga")
def jenga_cmd(
    source: str | None,
    camera_file: Path | None,
    target: str | None,
    detector: str,
    frames: int | None,
    levels: int | None,
    track: bool,
    topic: str | None,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """A Jenga tower's pose, levels and slots, with missing and pushed blocks, in SOURCE (a
    photo, a folder of photos, a video or a ROS bag; default: rendered towers with ground
    truth). Writes
    tower.json, towers/, tower.cao, trajectory.tum, frames/, metrics.json and report.html.
    With --track: the target block tracked through SOURCE (tracking.csv, trajectory.tum).
    """
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.jenga import run_jenga
    from robopercept.pipelines.jenga_track import run_jenga_track

    still = (
        "frames_fitted",
        "levels_found_first",
        "slots_present",
        "slots_missing",
        "truth_levels_correct",
        "truth_slots_correct",
        "truth_missing_recall",
        "truth_rot_deg_median",
        "truth_trans_mm_median",
    )
    tracked = (
        "frames",
        "lost_frames",
        "reinitialisations",
        "track_ms_median",
        "truth_median_mm",
        "truth_median_deg",
    )
    run_fn, n_default, keys = (run_jenga_track, 40, tracked) if track else (run_jenga, 3, still)
    with progress_bar(quiet) as update:
        run = run_fn(
            _bag_images(source, topic),
            out=out,
            seed=seed,
            progress=update,
            camera=None if camera_file is None else _load_camera(camera_file),
            target=_target(target),
            detector=detector,
            n_frames=n_default if frames is None else frames,
            levels=levels,
        )
    _echo_metrics(
        run.metrics,
        keys,
        quiet,
    )
    _echo_done(out, run.report_path, quiet)


#: commands ``robopercept sweep`` can run (pipelines/sweep.PIPELINES; listed here so that
#: ``--help`` does not import the pipelines)
_SWEEPABLE = (
    "calibrate",
    "sim",
    "drone",
    "track",
    "range",
    "slam",
    "force",
    "map",
    "localize",
    "shop",
    "recognize",
)


def run_cli_pipeline(
    source: str | None,
    *,
    out: str,
    seed: int,
    pipeline: str,
    args: tuple[str, ...] = (),
    **vary: Any,
) -> dict[str, float]:
    """Run ``robopercept PIPELINE [ARGS] [SOURCE] --out OUT --seed SEED`` in this process and
    return its metrics.json numbers (the runner of ``robopercept sweep``; raises on failure).
    """
    import contextlib
    import io
    import json

    argv = [pipeline, *args]
    for k, v in vary.items():
        argv += [f"--{k.replace('_', '-')}", str(v)]
    argv += [*([source] if source is not None else []), "--out", str(out)]
    argv += ["--seed", str(seed), "--quiet"]
    with contextlib.redirect_stdout(io.StringIO()):
        cli.main(args=argv, prog_name="robopercept", standalone_mode=False)
    data = json.loads((Path(out) / "metrics.json").read_text(encoding="utf-8"))
    return {
        k: float("nan") if v is None else float(v)
        for k, v in data.items()
        if k != "meta" and (v is None or isinstance(v, (int, float)))
    }


def _parse_vary(
    _ctx: click.Context, _param: click.Parameter, value: tuple[str, ...]
) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for item in value:
        key, sep, vals = item.partition("=")
        values = [v.strip() for v in vals.split(",") if v.strip()]
        if not sep or not key.strip() or not values:
            raise click.BadParameter(f"expected OPTION=V1,V2,... (e.g. robot=1,2,3), got {item!r}")
        out[key.strip().lstrip("-")] = values
    return out


@cli.command(context_settings={"ignore_unknown_options": True})
@click.argument("pipeline", type=click.Choice(list(_SWEEPABLE)))
@click.argument("args", nargs=-1, type=click.UNPROCESSED)
@click.option(
    "--seeds", default="0-9", show_default=True, help="Seeds: a range 0-9, a list 0,3,7 or both."
)
@click.option(
    "--source",
    "sources",
    multiple=True,
    type=click.Path(exists=True),
    help="A dataset to run on (repeat for several); default: the pipeline's embedded data.",
)
@click.option(
    "--vary",
    multiple=True,
    callback=_parse_vary,
    help="Sweep a pipeline option too: OPTION=V1,V2 (e.g. robot=1,2,3,4,5); repeatable.",
)
@click.option(
    "--scheduler",
    default="local",
    show_default=True,
    help="serial, local (a Dask LocalCluster) or a Dask scheduler address (tcp://host:8786).",
)
@click.option(
    "--workers",
    type=Number(int, 1, 1024),
    default=2,
    show_default=True,
    help="Workers of the local cluster.",
)
@click.option("--out", default="out/sweep", show_default=True, type=click.Path(path_type=Path))
@click.option("--quiet", is_flag=True, help="No progress bar, only the report path.")
def sweep(
    pipeline: str,
    args: tuple[str, ...],
    seeds: str,
    sources: tuple[str, ...],
    vary: dict[str, list[str]],
    scheduler: str,
    workers: int,
    out: Path,
    quiet: bool,
) -> None:
    """Run PIPELINE over --seeds (and datasets, option values) and summarise every metric.

    ARGS after the pipeline name (use -- before them) are passed to every run, e.g.
    robopercept sweep range --seeds 0-9 -- --features lda --no-gbp.
    Writes sweep.csv, metrics.json (mean/median/std/min/max per metric), report.html, runs/.
    """
    import functools

    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.sweep import run_sweep

    for a in args:
        if a in ("--out", "--seed") or a.startswith(("--out=", "--seed=")):
            raise click.BadParameter(f"{a}: the sweep sets each run's --out and --seed itself")
    runner = functools.partial(run_cli_pipeline, pipeline=pipeline, args=tuple(args))
    runner.__name__ = pipeline  # type: ignore[attr-defined]
    with progress_bar(quiet) as update:
        res = run_sweep(
            list(sources) or None,
            out=out,
            progress=update,
            pipeline=runner,
            seeds=seeds,
            vary=vary,
            scheduler=scheduler,
            n_workers=workers,
        )
    if not quiet:
        click.echo(f"  runs: {res.metrics['runs']} ({res.metrics['runs_failed']} failed)")
        for m, st in res.result.summary().items():
            if any(h in m for h in ("rmse", "coverage95", "mota", "idf1", "hota", "nees")):
                click.echo(
                    f"  {m}: median {st['median']:.4g}, min {st['min']:.4g}, max {st['max']:.4g}"
                )
    _echo_done(out, res.report_path, quiet)


@cli.command()
@run_options("out/demo")
def demo(out: Path, seed: int, quiet: bool) -> None:
    """Run every pipeline on embedded data and write one combined report."""
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.demo import run_demo

    with progress_bar(quiet) as update:
        run = run_demo(out=out, seed=seed, progress=update)
    if not quiet:
        for k, v in run.metrics.items():
            if k.endswith(("rms_px", "err_pct", "err_px")):
                click.echo(f"  {k}: {v:.4g}")
    _echo_done(out, run.report_path, quiet)


def _parse_size(value: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"expected WIDTHxHEIGHT like 640x480, got {value!r}") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise click.BadParameter(f"each side must be 16..8192 px, got {value!r}")
    return w, h


@cli.command()
@click.argument("scene", required=False, type=click.Choice(["jenga", "store", "facade"]))
@click.option(
    "--n",
    "n",
    default=50,
    show_default=True,
    type=Number(int, 1, 10_000_000),
    help="Images to render.",
)
@click.option(
    "--workers", default=1, show_default=True, type=Number(int, 1, 256), help="Rendering processes."
)
@click.option("--size", default="640x480", show_default=True, help="Image size WIDTHxHEIGHT.")
@click.option(
    "--backgrounds",
    type=click.Path(path_type=Path),
    default=None,
    help="Folder of photos used as backdrops behind half of the images.",
)
@click.option(
    "--min-area",
    default=20,
    show_default=True,
    type=Number(int, 1),
    help="Instances with fewer visible px are not annotated.",
)
@click.option(
    "--segmentation",
    type=click.Choice(["rle", "polygon"]),
    default="rle",
    show_default=True,
    help="Mask encoding: exact RLE, or outline polygons for tools that read only polygons.",
)
@run_options("out/dataset")
def dataset(
    scene: str | None,
    n: int,
    workers: int,
    size: str,
    backgrounds: Path | None,
    min_area: int,
    segmentation: str,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Render a synthetic instance-segmentation dataset of SCENE (default: jenga) in COCO format.

    Scenes: jenga (tower blocks), store (products by class, from the aisles), facade (windows
    and people). Writes --out/images/, depth/ (uint16 mm), annotations.json (COCO instances
    with RLE masks and per-instance truth), examples, metrics.json and report.html. The same
    --seed gives the same files whatever --workers.
    """  # fmt: skip
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.dataset import run_dataset

    wh = _parse_size(size)
    with progress_bar(quiet) as update:
        run = run_dataset(
            scene,
            out=out,
            seed=seed,
            progress=update,
            n=n,
            workers=workers,
            size=wh,
            backgrounds=backgrounds,
            min_area=min_area,
            segmentation=segmentation,
        )
    if not quiet:
        m = run.metrics
        click.echo(
            f"{m['images']} images, {m['instances']} instances, "
            f"{m['images_per_minute']:.0f} images/min"
        )
    _echo_done(out, run.report_path, quiet)


@cli.command()
@click.argument("dataset_dir", required=False, type=click.Path(path_type=Path))
@click.option(
    "--val",
    type=click.Path(path_type=Path),
    default=None,
    help="Validation dataset (default: the last 10 % of DATASET's images).",
)
@click.option(
    "--minutes",
    type=Number(float, 0.01),
    default=None,
    help="Wall-time budget (the cosine schedule follows the clock).",
)
@click.option(
    "--steps",
    type=Number(int, 1),
    default=None,
    help="Optimiser steps (default 600 when --minutes is not given).",
)
@click.option(
    "--width",
    default=16,
    show_default=True,
    type=Number(int, 4, 128),
    help="Network width (channels of the first level).",
)
@click.option(
    "--batch", default=8, show_default=True, type=Number(int, 1, 1024), help="Batch size."
)
@click.option(
    "--crop",
    default="320x240",
    show_default=True,
    help="Training crop WIDTHxHEIGHT (multiples of 16).",
)
@click.option(
    "--val-every",
    default=200,
    show_default=True,
    type=Number(int, 1),
    help="Steps between validations and checkpoints.",
)
@click.option(
    "--warmup",
    default=100,
    show_default=True,
    type=Number(int, 0),
    help="Steps of linear learning-rate warm-up.",
)
@click.option("--threads", type=Number(int, 1, 256), default=None, help="torch threads.")
@click.option(
    "--resume",
    is_flag=True,
    help="Continue an interrupted run (its OUT.interrupted.pt) or --out's checkpoint.pt "
    "(same data and options).",
)
@run_options("out/train")
def train(
    dataset_dir: Path | None,
    val: Path | None,
    minutes: float | None,
    steps: int | None,
    width: int,
    batch: int,
    crop: str,
    val_every: int,
    warmup: int,
    threads: int | None,
    resume: bool,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Train an instance segmenter on DATASET (a COCO folder from robopercept dataset).

    Writes --out/model.onnx (the best validation mask AP), checkpoint.pt, model_card.json,
    metrics.json and report.html. Without DATASET: 24 rendered Jenga images. An interrupted
    run leaves --out as it was and keeps its last checkpoint in OUT.interrupted.pt, which
    --resume continues. Needs 'robopercept[train]' (torch).
    """  # fmt: skip
    import shutil
    import tempfile

    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.train import run_train

    cw, ch = _parse_size(crop)
    kept = out.with_name(out.name + ".interrupted.pt")
    with tempfile.TemporaryDirectory() as tmp:
        resume_from = None
        if resume:
            ck = kept if kept.is_file() else out / "checkpoint.pt"
            if not ck.is_file():
                raise click.UsageError(
                    f"--resume: no {kept.name} beside {out} and no checkpoint.pt in it"
                )
            resume_from = Path(tmp) / "checkpoint.pt"  # --out is replaced by the new run
            shutil.copyfile(ck, resume_from)
        with progress_bar(quiet) as update, _hint_on_interrupt(kept):
            run = run_train(
                dataset_dir,
                out=out,
                seed=seed,
                progress=update,
                val=val,
                minutes=minutes,
                steps=steps,
                width=width,
                batch=batch,
                crop=(cw, ch),
                val_every=val_every,
                warmup=warmup,
                threads=threads,
                resume_from=resume_from,
                keep_interrupted=kept,
            )
    kept.unlink(missing_ok=True)  # the finished run's checkpoint.pt supersedes it
    if not quiet:
        m = run.metrics
        click.echo(
            f"mask AP {m['mask_ap']:.3f} (AP50 {m['mask_ap50']:.3f}) after {m['steps']} steps"
        )
    _echo_done(out, run.report_path, quiet)


@contextlib.contextmanager
def _hint_on_interrupt(kept: Path) -> Iterator[None]:
    """Tell the user where an interrupted training run's checkpoint is."""
    before = kept.stat().st_mtime_ns if kept.is_file() else None
    try:
        yield
    except BaseException:
        if kept.is_file() and kept.stat().st_mtime_ns != before:
            click.echo(
                f"training stopped: checkpoint kept in {kept}; continue with --resume", err=True
            )
        raise


@cli.command()
@click.argument("paths", nargs=-1, type=click.Path(path_type=Path))
def models(paths: tuple[Path, ...]) -> None:
    """List the bundled models and any ONNX files in PATHS (files or folders).

    Shows each model's task, licence, input and output shapes, and its measured accuracy (the
    bundled models' from their tests; a trained model's from the model_card.json beside it).
    """
    from robopercept.errors import InvalidInputError
    from robopercept.models import BUNDLED, bundled_path, model_info

    def show(title: str, info: dict, extra: dict | None = None) -> None:
        click.echo(title)
        for k, v in {**(extra or {}), **info}.items():
            if k != "path":
                click.echo(f"  {k}: {v}")

    for name, d in BUNDLED.items():
        show(f"{name} (bundled): {bundled_path(name)}", model_info(bundled_path(name)), d)
    for p in paths:
        files = sorted(p.rglob("*.onnx")) if p.is_dir() else [p]
        if not p.exists():
            raise InvalidInputError(f"{p}: no such file or folder")
        if not files:
            click.echo(f"{p}: no .onnx files")
        for f in files:
            show(str(f), model_info(f))


_LABEL_FORMATS = ("kitti", "yolo", "coco", "voc")


@cli.command()
@click.argument("source", required=False, type=click.Path(path_type=Path))
@click.option(
    "--from",
    "src_format",
    default=None,
    type=click.Choice(_LABEL_FORMATS),
    help="Format of SOURCE.",
)
@click.option(
    "--to",
    "dst_format",
    default="yolo",
    show_default=True,
    type=click.Choice(_LABEL_FORMATS),
    help="Format to write.",
)
@click.option(
    "--images",
    type=click.Path(path_type=Path),
    default=None,
    help="Image folder (sizes for YOLO, examples); default: beside the labels.",
)
@click.option(
    "--classes",
    default=None,
    help="Class map SRC=DST,... ('-' drops a class) or a YAML mapping file.",
)
@click.option(
    "--dontcare",
    type=click.Choice(["ignore", "drop"]),
    default="ignore",
    show_default=True,
    help="KITTI DontCare / COCO crowd regions: keep as ignore regions or drop.",
)
@click.option(
    "--max-truncation",
    type=Number(float, 0, 1),
    default=None,
    help="KITTI: objects more truncated become ignore regions.",
)
@click.option(
    "--max-occlusion",
    type=Number(int, 0, 3),
    default=None,
    help="KITTI: objects more occluded (0-3) become ignore regions.",
)
@click.option(
    "--val",
    type=Number(float, 0, 1),
    default=0.0,
    show_default=True,
    help="YOLO: fraction of the images put in the val split (by a hash of each name and --seed).",
)
@click.option(
    "--test",
    "test_fraction",
    type=Number(float, 0, 1),
    default=0.0,
    show_default=True,
    help="YOLO: fraction of the images put in the test split.",
)
@run_options("out/convert")
def convert(
    source: Path | None,
    src_format: str | None,
    dst_format: str,
    images: Path | None,
    classes: str | None,
    dontcare: str,
    max_truncation: float | None,
    max_occlusion: int | None,
    val: float,
    test_fraction: float,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Convert the labels in SOURCE (--from FORMAT) between KITTI, YOLO, COCO and Pascal VOC.

    Writes the converted labels under --out/labels/, examples drawn on their images,
    metrics.json (objects per class, filtered, ignore regions) and report.html. Without SOURCE:
    the simulated crossing sequence's truth boxes.
    """
    from robopercept.pipelines.labels import run_convert

    if source is not None and src_format is None:
        raise click.UsageError("--from FORMAT is needed with SOURCE (kitti, yolo, coco or voc)")
    run = run_convert(
        source,
        out=out,
        src_format=src_format or "kitti",
        dst_format=dst_format,
        images=images,
        classes=classes,
        dontcare=dontcare,
        max_truncation=max_truncation,
        max_occlusion=max_occlusion,
        val=val,
        test=test_fraction,
        seed=seed,
    )
    if not quiet:
        m = run.metrics
        click.echo(f"{m['frames']} frame(s), {m['objects']} object(s) written as {dst_format}")
    _echo_done(out, run.report_path, quiet)


@cli.group()
def labels() -> None:
    """Look at label files (KITTI, YOLO, COCO, VOC)."""


@labels.command("show")
@click.argument("source", required=False, type=click.Path(path_type=Path))
@click.option(
    "--format",
    "fmt",
    default="yolo",
    show_default=True,
    type=click.Choice(_LABEL_FORMATS),
    help="Format of SOURCE.",
)
@click.option(
    "--images",
    type=click.Path(path_type=Path),
    default=None,
    help="Image folder; default: beside the labels.",
)
@click.option(
    "--limit",
    type=Number(int, 0, 10**6),
    default=0,
    show_default=True,
    help="Draw at most this many images (0: all).",
)
@run_options("out/labels")
def labels_show(
    source: Path | None,
    fmt: str,
    images: Path | None,
    limit: int,
    out: Path,
    seed: int,
    quiet: bool,
) -> None:
    """Draw the labels in SOURCE on their images (--out/frames/*.png, report.html); without
    SOURCE, the simulated crossing sequence's truth boxes.
    """
    from robopercept.cli._progress import progress_bar
    from robopercept.pipelines.labels import run_labels_show

    with progress_bar(quiet) as update:
        run = run_labels_show(
            source, out=out, fmt=fmt, images=images, limit=limit, seed=seed, progress=update
        )
    _echo_done(out, run.report_path, quiet)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, mapping robopercept errors to one line and exit status 2."""
    args = sys.argv[1:] if argv is None else argv
    debug = "--debug" in args or os.environ.get(_DEBUG_ENV) == "1"
    try:
        cli.main(args=args, prog_name="robopercept", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return int(exc.exit_code)
    except click.ClickException as exc:
        exc.show()
        return int(exc.exit_code)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return 1
    except RoboperceptError as exc:
        if debug:
            raise
        click.echo(f"error: {exc}", err=True)
        return 2
    except OSError as exc:  # disk full, read-only or vanished output: the environment, not a bug
        if debug:
            raise
        where = f": {exc.filename}" if exc.filename else ""
        click.echo(f"error: {exc.strerror or exc}{where}", err=True)
        return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
