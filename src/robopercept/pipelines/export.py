"""A run directory's results as one MCAP file that Foxglove (or any ROS 2 tool) opens.

Reads the files every pipeline writes under the same names (DESIGN section 6): the estimate
``trajectory.tum`` (and ``groundtruth.tum`` when there is one) become ``geometry_msgs/PoseStamped``
streams, a ``nav_msgs/Path`` and the ``map -> base_link`` TF; the SLAM map ``landmarks.csv``
(``id,x,y[,var_x,cov_xy,var_y]``) becomes a ``visualization_msgs/MarkerArray`` with 2-sigma
ellipses; ``map.yaml`` a ``nav_msgs/OccupancyGrid``; MOTChallenge ``tracks.txt`` one
``visualization_msgs/ImageMarker`` box outline per track and frame (coloured by id).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.errors import InvalidInputError

__all__ = ["export_mcap", "landmark_ellipse", "read_landmark_map", "recorded_frame_rate"]


def _colour(k: int) -> tuple[float, float, float]:
    rng = np.random.default_rng(int(k) % 997)
    return tuple(float(v) for v in rng.uniform(0.2, 1.0, 3))  # type: ignore[return-value]


def _poses(w, topic: str, traj, frame: str) -> float:
    T = w.T
    stamps = traj.stamp
    if traj.poses.shape[1] == 3:  # planar
        xyz = np.column_stack([traj.poses[:, :2], np.zeros(len(traj))])
        th = traj.poses[:, 2]
        quat = np.column_stack([np.zeros((len(th), 2)), np.sin(th / 2), np.cos(th / 2)])
    else:
        xyz, quat = traj.poses[:, :3], traj.poses[:, 3:7]
    path = []
    for t, p, q in zip(stamps, xyz, quat, strict=True):
        ps = T["geometry_msgs/msg/PoseStamped"](
            header=w.header(float(t), frame), pose=w.pose(*p, q)
        )
        w.add(f"{topic}/pose", "geometry_msgs/msg/PoseStamped", float(t), ps)
        path.append(ps)
    end = float(stamps[-1])
    w.add(
        f"{topic}/path",
        "nav_msgs/msg/Path",
        end,
        T["nav_msgs/msg/Path"](header=w.header(end, frame), poses=path),
    )
    return end


def read_landmark_map(path: Path) -> np.ndarray | None:
    """A run's ``landmarks.csv`` map as rows ``(L, 3 or 6)``.

    Columns id, x, y[, var_x, cov_xy, var_y]; None for another table under that name (the
    tracker's landmark sightings).
    """
    lines = path.read_text(encoding="utf-8").splitlines()
    if not lines or not lines[0].startswith("id,x,y"):
        return None
    return np.loadtxt(lines[1:], delimiter=",", ndmin=2) if len(lines) > 1 else np.zeros((0, 3))


def landmark_ellipse(row: np.ndarray) -> tuple[np.ndarray, float]:
    """2-sigma half axes ``(2,)`` m (major first) and the major axis's angle rad.

    Of one :func:`read_landmark_map` row (1 cm where it has no covariance).
    """
    cov = np.array([[row[3], row[4]], [row[4], row[5]]]) if len(row) >= 6 else np.eye(2) * 1e-4
    ev, evec = np.linalg.eigh(np.nan_to_num(cov, nan=1e-4))
    return 2 * np.sqrt(np.maximum(ev[::-1], 1e-8)), float(np.arctan2(evec[1, 1], evec[0, 1]))


def recorded_frame_rate(d: Path) -> float:
    """Frames per second a run recorded in ``metrics.json`` (meta.frame_rate), else 25."""
    with contextlib.suppress(OSError, ValueError, KeyError, TypeError, AttributeError):
        return float(json.loads((d / "metrics.json").read_text())["meta"].get("frame_rate") or 25.0)
    return 25.0


def _landmarks(w, path: Path, t: float) -> int:
    a = read_landmark_map(path)
    if a is None:
        return 0  # another table (e.g. the tracker's landmark sightings): not a map
    T = w.T
    markers = []
    for row in a:
        i, x, y = int(row[0]), float(row[1]), float(row[2])
        half, ang = landmark_ellipse(row)
        r, g, b = _colour(i)
        for ns, shape, scale, alpha in (
            ("landmark", 3, (0.15, 0.15, 0.5), 1.0),  # CYLINDER
            ("2-sigma", 2, (*(2 * half), 0.02), 0.35),  # SPHERE (scale: full axes)
        ):
            markers.append(
                w.marker(t, "map", ns, i, shape, (x, y), ang, scale, (r, g, b, alpha), str(i))
            )
    w.add(
        "/robopercept/landmarks",
        "visualization_msgs/msg/MarkerArray",
        t,
        T["visualization_msgs/msg/MarkerArray"](markers=markers),
    )
    return len(a)


def _grid(w, yaml_path: Path, t: float) -> tuple[int, int]:
    from robopercept.mapping.occupancy import load_map_server

    g = load_map_server(yaml_path)
    T = w.T
    lo = g.log_odds
    occ = np.where(lo > 0, 100, np.where(lo < 0, 0, -1)).astype(np.int8)
    o = g.origin
    info = T["nav_msgs/msg/MapMetaData"](
        map_load_time=w.header(t, "").stamp,
        resolution=float(g.resolution),
        width=int(lo.shape[1]),
        height=int(lo.shape[0]),
        origin=w.pose(o.x, o.y, 0.0, (0.0, 0.0, np.sin(o.theta / 2), np.cos(o.theta / 2))),
    )
    w.add(
        "/robopercept/map",
        "nav_msgs/msg/OccupancyGrid",
        t,
        T["nav_msgs/msg/OccupancyGrid"](header=w.header(t, "map"), info=info, data=occ.reshape(-1)),
    )
    return int(lo.shape[1]), int(lo.shape[0])


def _tracks(w, path: Path, rate: float) -> int:
    from robopercept.io.motchallenge import read_mot

    m = read_mot(path)
    T = w.T
    P = T["geometry_msgs/msg/Point"]
    for f, i, (x1, y1, x2, y2) in zip(m.frame, m.id, m.xyxy, strict=True):
        t = (int(f) - 1) / rate
        r, g, b = _colour(int(i))
        c = T["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=1.0)
        pts = [
            P(x=float(u), y=float(v), z=0.0)
            for u, v in ((x1, y1), (x2, y1), (x2, y2), (x1, y2), (x1, y1))
        ]
        marker = T["visualization_msgs/msg/ImageMarker"](
            header=w.header(t, "camera"),
            ns="track",
            id=int(i),
            type=4,
            action=0,  # LINE_STRIP
            position=P(x=0.0, y=0.0, z=0.0),
            scale=2.0,
            outline_color=c,
            filled=0,
            fill_color=T["std_msgs/msg/ColorRGBA"](r=0.0, g=0.0, b=0.0, a=0.0),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=int(1e9 / rate)),
            points=pts,
            outline_colors=[],
        )
        w.add("/robopercept/tracks", "visualization_msgs/msg/ImageMarker", t, marker)
    return len(m)


def export_mcap(
    run: str | os.PathLike[str], path: str | os.PathLike[str], *, scans: Any = None
) -> dict[str, int]:
    """Write the results in run directory ``run`` to the MCAP file ``path``.

    ``scans`` (a :class:`~robopercept.io.carmen.LaserLog`, the run's input when the caller has
    it) become ``sensor_msgs/LaserScan`` on ``/robopercept/scan`` in ``base_link``, which the
    estimate's TF places. Returns what was written (messages per kind). Raises when the run
    holds nothing to export or ``path`` exists (an MCAP is never overwritten).
    """
    from robopercept.io.rosbag import BagWriter, _add_tf
    from robopercept.io.tum import read_tum

    d, target = Path(run), Path(path)
    if target.exists():
        raise InvalidInputError(f"--mcap {target}: exists; choose another file")
    stage = target.with_name(f".{target.name}.bag")
    if stage.exists():
        shutil.rmtree(stage)
    counts: dict[str, int] = {}
    w = BagWriter(stage)
    end = 0.0
    if (d / "trajectory.tum").is_file():
        est = read_tum(d / "trajectory.tum", repeated_stamps=True)
        end = _poses(w, "/robopercept/estimate", est, "map")
        for t, p in zip(est.stamp, est.poses, strict=True):
            _add_tf(w, float(t), "map", "base_link", p[:3], p[3:7])
        counts["poses"] = len(est)
    for name in ("groundtruth.tum", "reference.tum"):
        if (d / name).is_file():
            counts["truth_poses"] = len(read_tum(d / name, repeated_stamps=True))
            _poses(w, "/robopercept/truth", read_tum(d / name, repeated_stamps=True), "map")
            break
    if (d / "landmarks.csv").is_file():
        n = _landmarks(w, d / "landmarks.csv", end)
        if n:
            counts["landmarks"] = n
    if (d / "map.yaml").is_file():
        counts["map_cells"] = int(np.prod(_grid(w, d / "map.yaml", end)))
    if (d / "tracks.txt").is_file():
        counts["track_boxes"] = _tracks(w, d / "tracks.txt", recorded_frame_rate(d))
    if counts and scans is not None and len(scans):
        rmax = float(scans.max_range)
        for t, r in zip(scans.stamps, np.asarray(scans.ranges, dtype=np.float64), strict=True):
            r = np.where(np.isfinite(r) & (r > 0) & (r < rmax), r, np.nan)  # no return: +inf
            w.laser_scan("/robopercept/scan", float(t), r, scans.angles, rmax, "base_link")
        counts["scans"] = len(scans)
    if not counts:
        raise InvalidInputError(
            f"{d}: no trajectory.tum, landmarks.csv, map.yaml or tracks.txt to export"
        )
    w.close()
    mcap = next(stage.glob("*.mcap"))
    os.replace(mcap, target)
    shutil.rmtree(stage, ignore_errors=True)
    return counts
