"""A run directory's results as one Rerun recording (``.rrd``) that ``rerun FILE.rrd`` opens.

Reads the same files as the MCAP export (DESIGN section 6, :mod:`robopercept.pipelines.export`):

- ``trajectory.tum`` -> ``world/estimate``: the pose over time (``Transform3D`` on the
  ``stamp`` timeline) with a point at the robot, and the whole path as one static line strip;
  ``groundtruth.tum`` / ``reference.tum`` -> ``world/truth`` alike;
- ``landmarks.csv`` (a SLAM map) -> ``world/landmarks`` points labelled with their ids and
  ``world/landmarks/sigma2``: 2-sigma covariance ellipses (flat ``Ellipsoids3D``);
- ``map.yaml`` -> ``map/occupancy``: the occupancy grid as an image (occupied black, free white,
  unknown grey; north up); with the run's scans, a ``map`` run's grid as it grew ->
  ``map/building`` (the scans up to each stamp on the final poses; the last image is
  ``map.yaml`` to ``trajectory.tum``'s precision);
- MOTChallenge ``tracks.txt`` -> ``camera/tracks``: one box per track and frame (class id = track
  id, labelled), on the ``frame`` and ``stamp`` timelines;
- ``predicted_scans.npz`` (the range pipeline's GP scans) -> ``world/range``: per test pose (the
  ``scan`` timeline) the predicted scan as a line strip around the pose, its 2-sigma band
  (``band_lo`` / ``band_hi``: range -/+ 2 sd, clipped at 0) and the true ranges (``truth``).

A run directory holds no input frames or scans, so the caller may pass them (the CLI re-opens
the run's input): ``frames`` -> ``camera/image``, JPEG-encoded under the boxes on the same
timelines (at most ``max_frames``, evenly strided when the source knows its length); ``scans`` (a laser log) -> ``world/estimate/robot/scan``: each scan's returns as
points in the robot frame at its stamp, so the viewer places them with the estimated pose
(at most ``max_scans`` scans, evenly strided; no-return beams left out).

Stamps above 1e8 s are logged as wall-clock timestamps, others as durations from zero.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.extras import require
from robopercept.pipelines.export import landmark_ellipse, read_landmark_map, recorded_frame_rate

__all__ = ["export_rerun"]

APPLICATION_ID = "robopercept"


def _time_column(rr, stamps: np.ndarray):
    if len(stamps) and float(np.min(stamps)) > 1e8:
        return rr.TimeColumn("stamp", timestamp=stamps)
    return rr.TimeColumn("stamp", duration=stamps)


def _trajectory(rr, rec, entity: str, path: Path) -> int:
    from robopercept.io.tum import read_tum

    traj = read_tum(path, repeated_stamps=True)
    p = traj.poses
    if p.shape[1] == 3:  # planar x y yaw
        xyz = np.column_stack([p[:, :2], np.zeros(len(p))])
        quat = np.column_stack([np.zeros((len(p), 2)), np.sin(p[:, 2] / 2), np.cos(p[:, 2] / 2)])
    else:
        xyz, quat = p[:, :3], p[:, 3:7]
    index = [_time_column(rr, np.asarray(traj.stamp, dtype=np.float64))]
    rec.send_columns(
        f"{entity}/robot",
        indexes=index,
        columns=rr.Transform3D.columns(translation=xyz, quaternion=quat),
    )
    rec.send_columns(
        f"{entity}/robot/position",
        indexes=index,
        columns=rr.Points3D.columns(positions=np.zeros_like(xyz)),
    )
    rec.log(f"{entity}/path", rr.LineStrips3D([xyz]), static=True)
    return len(p)


def _landmarks(rr, rec, path: Path) -> int:
    a = read_landmark_map(path)
    if a is None or not len(a):
        return 0  # another table (the tracker's landmark sightings) or an empty map
    ids = a[:, 0].astype(np.int64)
    xyz = np.column_stack([a[:, 1:3], np.zeros(len(a))])
    rec.log(
        "world/landmarks",
        rr.Points3D(xyz, class_ids=ids, labels=[str(i) for i in ids], radii=0.05),
        static=True,
    )
    half, ang = zip(*(landmark_ellipse(row) for row in a), strict=True)
    ang = np.asarray(ang)
    quat = np.column_stack([np.zeros((len(a), 2)), np.sin(ang / 2), np.cos(ang / 2)])
    rec.log(
        "world/landmarks/sigma2",
        rr.Ellipsoids3D(
            centers=xyz,
            half_sizes=np.column_stack([np.asarray(half), np.full(len(a), 0.01)]),
            quaternions=quat,
            class_ids=ids,
        ),
        static=True,
    )
    return len(a)


def _grid(rr, rec, yaml_path: Path) -> int:
    from robopercept.mapping.occupancy import load_map_server

    grid = load_map_server(yaml_path)  # cells at p = 0.9 / 0.5 / 0.1: any thresholds between
    img = _occupancy_image(grid, 0.65, 0.196)
    rec.log("map/occupancy", rr.Image(np.ascontiguousarray(img)), static=True)
    return int(img.size)


def _occupancy_image(grid: Any, occupied: float, free: float) -> np.ndarray:
    """The grid as map.yaml shows it: occupied black, free white, unknown grey; row 0 north."""
    from robopercept.mapping.occupancy import ternary

    t = ternary(grid, occupied, free)
    return np.where(t == 100, 0, np.where(t == 0, 255, 128)).astype(np.uint8)[::-1]


def _map_over_time(rr, rec, d: Path, log: Any, max_maps: int) -> int:
    """A ``map`` run's grid from the scans up to each of at most ``max_maps`` stamps.

    Built on the run's final poses (``trajectory.tum``) on ``map.yaml``'s grid with the run's
    beam range, in the integration's own batches of 64 scans, so the last one is ``map.yaml``
    (but where ``trajectory.tum``'s 9 decimals move a beam sample across a cell edge).
    Returns 0 (nothing logged) for other runs or when ``log`` is not the run's input.
    """
    import json

    import cv2
    import yaml

    from robopercept.io.tum import read_tum
    from robopercept.mapping.occupancy import integrate_scans, load_map_server

    try:
        meta = json.loads((d / "metrics.json").read_text(encoding="utf-8")).get("meta", {})
    except (OSError, ValueError):
        return 0
    traj_path = d / "trajectory.tum"
    if meta.get("command") != "map" or not traj_path.is_file():
        return 0
    traj = read_tum(traj_path, planar=True, repeated_stamps=True)
    st = np.asarray(log.stamps, dtype=np.float64)
    order = np.argsort(st, kind="stable")
    if len(order) != len(traj) or not np.allclose(st[order], traj.stamp, rtol=0, atol=1e-6):
        return 0
    yml = d / "map.yaml"
    info = yaml.safe_load(yml.read_text(encoding="utf-8"))
    occupied, free = float(info.get("occupied_thresh", 0.65)), float(info.get("free_thresh", 0.196))
    grid = load_map_server(yml)
    grid.log_odds = np.zeros_like(grid.log_odds)
    ranges = np.asarray(log.ranges, dtype=np.float64)[order]
    batch = 64  # integrate_scans' default: its clamp runs once per batch
    step = batch * max(1, -(-len(order) // (batch * max_maps)))
    ends, blobs = [], []
    for a in range(0, len(order), step):
        b = min(a + step, len(order))
        integrate_scans(
            grid,
            traj.poses[a:b],
            ranges[a:b],
            log.angles,
            max_range=log.max_range,
            clear_range=float(meta.get("beam_range_m", 20.0)),
            batch=batch,
        )
        ok, buf = cv2.imencode(".png", _occupancy_image(grid, occupied, free))
        if not ok:
            raise InvalidInputError(f"{yml}: cannot encode the map as PNG")
        ends.append(b - 1)
        blobs.append(buf.tobytes())
    rec.send_columns(
        "map/building",
        indexes=[_time_column(rr, traj.stamp[np.asarray(ends)])],
        columns=rr.EncodedImage.columns(blob=blobs, media_type=["image/png"] * len(blobs)),
    )
    return len(blobs)


def _tracks(rr, rec, path: Path, rate: float) -> int:
    from robopercept.io.motchallenge import read_mot

    m = read_mot(path)
    frames = np.asarray(m.frame, dtype=np.int64)
    order = np.argsort(frames, kind="stable")
    frames, ids, xyxy = frames[order], np.asarray(m.id, dtype=np.int64)[order], m.xyxy[order]
    steps, counts = np.unique(frames, return_counts=True)
    rec.send_columns(
        "camera/tracks",
        indexes=[
            rr.TimeColumn("frame", sequence=steps),
            rr.TimeColumn("stamp", duration=(steps - 1) / rate),
        ],
        columns=rr.Boxes2D.columns(
            centers=(xyxy[:, :2] + xyxy[:, 2:]) / 2,
            half_sizes=(xyxy[:, 2:] - xyxy[:, :2]) / 2,
            class_ids=ids,
            labels=[str(i) for i in ids],
        ).partition(counts),
    )
    return len(ids)


def _range_scans(rr, rec, path: Path) -> int:
    z = np.load(path, allow_pickle=False)
    b, poses, r = z["bearing"], z["poses"], z["range"]
    sd = np.sqrt(np.maximum(z["range_var"], 0.0))
    n = len(poses)

    def strips(ranges: np.ndarray) -> np.ndarray:
        a = poses[:, 2:3] + b[None, :]
        x = poses[:, 0:1] + ranges * np.cos(a)
        y = poses[:, 1:2] + ranges * np.sin(a)
        return np.stack([x, y, np.zeros_like(x)], axis=-1).astype(np.float32)  # (n, B, 3)

    index = [rr.TimeColumn("scan", sequence=np.arange(n))]
    for name, ranges in (
        ("estimate", r),
        ("band_lo", np.maximum(r - 2 * sd, 0.0)),
        ("band_hi", r + 2 * sd),
        ("truth", z["true_range"]),
    ):
        pts = strips(np.asarray(ranges, dtype=np.float64))
        rec.send_columns(
            f"world/range/{name}",
            indexes=index,
            columns=rr.LineStrips3D.columns(strips=list(pts)).partition(np.ones(n, np.int64)),
        )
    xyz = np.column_stack([poses[:, :2], np.zeros(n)]).astype(np.float32)
    rec.send_columns(
        "world/range/robot",
        indexes=index,
        columns=rr.Points3D.columns(positions=xyz),
    )
    return n


def _frames(rr, rec, frames: Iterable[Any], rate: float, max_frames: int, quality: int = 85) -> int:
    import cv2

    total = getattr(frames, "n_frames", None)
    every = max(1, -(-int(total) // max_frames)) if total else 1
    n, idx, blobs = 0, [], []

    def flush() -> None:
        f = np.asarray(idx, dtype=np.int64)
        rec.send_columns(  # columns, not log(): no wall-clock log_time timeline
            "camera/image",
            indexes=[
                rr.TimeColumn("frame", sequence=f),
                rr.TimeColumn("stamp", duration=(f - 1) / rate),  # as the track boxes
            ],
            columns=rr.EncodedImage.columns(blob=blobs, media_type=["image/jpeg"] * len(blobs)),
        )
        idx.clear()
        blobs.clear()

    for k, fr in enumerate(frames):
        if k % every:
            continue
        ok, buf = cv2.imencode(".jpg", fr.image, [cv2.IMWRITE_JPEG_QUALITY, quality])
        if ok:
            idx.append(int(fr.index))
            blobs.append(buf.tobytes())
            n += 1
        if len(idx) == 64:  # bounded memory on long videos
            flush()
    if idx:
        flush()
    return n


def _scans(rr, rec, log: Any, max_scans: int) -> int:
    st = np.asarray(log.stamps, dtype=np.float64)
    idx = np.argsort(st, kind="stable")
    idx = idx[np.linspace(0, len(idx) - 1, min(len(idx), max_scans)).astype(np.int64)]
    r = np.asarray(log.ranges, dtype=np.float32)[idx]
    hit = np.isfinite(r) & (r > 0) & (r < log.max_range)
    a = np.broadcast_to(np.asarray(log.angles, dtype=np.float32), r.shape)
    xyz = np.column_stack([(r * np.cos(a))[hit], (r * np.sin(a))[hit], np.zeros(int(hit.sum()))])
    rec.send_columns(
        "world/estimate/robot/scan",
        indexes=[_time_column(rr, st[idx])],
        columns=rr.Points3D.columns(positions=xyz.astype(np.float32)).partition(hit.sum(axis=1)),
    )
    return len(idx)


def export_rerun(
    run: str | os.PathLike[str],
    path: str | os.PathLike[str],
    *,
    frames: Iterable[Any] | None = None,
    scans: Any = None,
    max_scans: int = 2000,
    max_frames: int = 2000,
    max_maps: int = 50,
) -> dict[str, int]:
    """Write the results in run directory ``run`` to the Rerun recording ``path`` (``.rrd``).

    ``frames`` (Frames with their 1-based ``index``, as ``tracks.txt`` numbers them) and
    ``scans`` (a :class:`~robopercept.io.carmen.LaserLog`) are the run's input, when the caller
    has it; with the scans, a ``map`` run's grid is also logged as it grew (``map/building``, at
    most ``max_maps`` PNG images on the ``stamp`` timeline). Returns what was written (rows per kind). Raises when the run holds nothing to export or
    ``path`` exists (a recording is never overwritten); written to a temporary file beside it
    and moved into place only when complete. Needs ``robopercept[viz]`` (``rerun-sdk``).
    """
    rr = require("rerun", "viz", "Rerun recordings")
    d, target = Path(run), Path(path)
    if target.exists():
        raise InvalidInputError(f"--rerun {target}: exists; choose another file")
    files = [
        d / n
        for n in (
            "trajectory.tum",
            "landmarks.csv",
            "map.yaml",
            "tracks.txt",
            "predicted_scans.npz",
        )
    ]
    truth = next((d / n for n in ("groundtruth.tum", "reference.tum") if (d / n).is_file()), None)
    if not any(f.is_file() for f in files):
        raise InvalidInputError(
            f"{d}: no trajectory.tum, landmarks.csv, map.yaml, tracks.txt or "
            "predicted_scans.npz to export"
        )
    stage = target.with_name(f".{target.name}.part")
    rec = rr.RecordingStream(APPLICATION_ID)  # a new recording id per export: never merged
    rec.save(stage)
    counts: dict[str, int] = {}
    try:
        if files[0].is_file():
            counts["poses"] = _trajectory(rr, rec, "world/estimate", files[0])
        if truth is not None:
            counts["truth_poses"] = _trajectory(rr, rec, "world/truth", truth)
        if files[1].is_file() and (n := _landmarks(rr, rec, files[1])):
            counts["landmarks"] = n
        if files[2].is_file():
            counts["map_cells"] = _grid(rr, rec, files[2])
        if files[3].is_file():
            counts["track_boxes"] = _tracks(rr, rec, files[3], recorded_frame_rate(d))
        if files[4].is_file():
            counts["range_scans"] = _range_scans(rr, rec, files[4])
        if frames is not None:
            counts["images"] = _frames(rr, rec, frames, recorded_frame_rate(d), max_frames)
        if scans is not None and len(scans):
            counts["scans"] = _scans(rr, rec, scans, max_scans)
            if files[2].is_file() and (n := _map_over_time(rr, rec, d, scans, max_maps)):
                counts["maps_over_time"] = n
    finally:
        rec.disconnect()  # flushes and writes the file's footer
    if not counts:
        stage.unlink(missing_ok=True)
        raise InvalidInputError(f"{d}: nothing to export (landmarks.csv is not a map)")
    os.replace(stage, target)
    return counts
