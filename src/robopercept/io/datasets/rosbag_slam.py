"""Landmark SLAM logs in ROS bags: a :class:`SlamLog` to a bag and back.

A landmark-SLAM bag has

* odometry: ``nav_msgs/Odometry`` (the wheel-odometry pose; increments are taken between
  consecutive steps),
* sightings: ``robopercept_msgs/msg/LandmarkSightings`` (:data:`~robopercept.io.rosbag.SIGHTINGS_MSG`:
  ids, ranges, bearings of one reading; ROS has no standard range-bearing message, so the bag
  carries the definition),
* optionally ground truth (``nav_msgs/Odometry``, as Gazebo's ``p3d`` plugin publishes it) and the
  true landmarks (``visualization_msgs/MarkerArray``: marker id = landmark id, which Foxglove
  and RViz draw).

Steps are synchronised by stamp: every odometry stamp and every sighting stamp inside the
odometry's time span is a step, with the odometry pose interpolated where a sighting falls between
two odometry messages; sightings outside the span are dropped and counted
(``counters["sightings_outside_odometry"]``). The noise parameters a log was made with (a
simulated run's ``alpha`` and sensor sigmas) travel in the bag's ``custom_data``
(``robopercept.slam``, JSON), so a written log runs with the same models.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.io.datasets.slamlog import SlamLog, odometry_between
from robopercept.io.rosbag import (
    SIGHTINGS_TYPE,
    BagWriter,
    _messages,
    _yaw_quaternion,
    bag_custom_data,
    bag_odometry,
    bag_topics,
)
from robopercept.types import Landmarks, Trajectory

__all__ = ["SlamTopics", "bag_landmarks", "bag_sightings", "slamlog_from_bag", "write_slam_bag"]

CUSTOM_KEY = "robopercept.slam"
_META_KEYS = ("source", "alpha", "landmark_sensor", "gps_antenna_m", "landmark_swap_fixed")


@dataclass(frozen=True)
class SlamTopics:
    """Topic names of a landmark-SLAM bag; ``truth`` / ``landmarks`` are used when present."""

    odom: str = "/odom"
    sightings: str = "/landmark_sightings"
    truth: str = "/ground_truth"
    landmarks: str = "/landmarks"

    @classmethod
    def parse(cls, spec: str | None) -> SlamTopics:
        """``"odom=/wheel_odom,sightings=/obs"``: the named topics replaced, the rest default."""
        if not spec:
            return cls()
        known = {f for f in cls.__dataclass_fields__}
        kw: dict[str, str] = {}
        for part in spec.split(","):
            key, sep, topic = part.strip().partition("=")
            if not sep or key.strip() not in known or not topic.strip():
                raise InvalidInputError(
                    f"--topics: expected KEY=TOPIC with KEY one of {', '.join(sorted(known))}, "
                    f"got {part.strip()!r}"
                )
            kw[key.strip()] = topic.strip()
        return cls(**kw)


def bag_sightings(
    path: str | os.PathLike[str], topic: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sightings of ``topic`` flattened, one row per sighting.

    Returns stamps ``(K,)`` s (each its message's), ids ``(K,)`` and ``(K, 2)`` range m,
    bearing rad.
    """
    t, ids, z = [], [], []
    for s, m in _messages(Path(path), topic, (SIGHTINGS_TYPE,)):
        n = len(m.ids)
        if len(m.ranges) != n or len(m.bearings) != n:
            raise DatasetFormatError(
                f"topic {topic!r}: the message at {s:.3f} s has {n} ids, {len(m.ranges)} ranges "
                f"and {len(m.bearings)} bearings",
                Path(path),
            )
        t.append(np.full(n, s))
        ids.append(np.asarray(m.ids, dtype=np.int64))
        z.append(np.column_stack([m.ranges, m.bearings]).reshape(n, 2))
    if not t:
        raise InvalidInputError(f"{path}: topic {topic!r} holds no message")
    zz = np.concatenate(z).astype(np.float64)
    if not np.isfinite(zz).all():
        k = int(np.flatnonzero(~np.isfinite(zz).all(axis=1))[0])
        raise DatasetFormatError(
            f"topic {topic!r}: non-finite range/bearing at {np.concatenate(t)[k]:.3f} s", Path(path)
        )
    return np.concatenate(t), np.concatenate(ids), zz


def bag_landmarks(path: str | os.PathLike[str], topic: str) -> Landmarks:
    """The landmarks of the last ``visualization_msgs/MarkerArray`` on ``topic``.

    Marker id -> landmark id, x/y of its pose; DELETE markers are skipped.
    """
    last = None
    for _, m in _messages(
        Path(path), topic, ("visualization_msgs/msg/MarkerArray", "visualization_msgs/MarkerArray")
    ):
        last = m
    if last is None:
        raise InvalidInputError(f"{path}: topic {topic!r} holds no message")
    mk = [k for k in last.markers if k.action == 0]  # ADD/MODIFY
    if not mk:
        return Landmarks.empty()
    ids = np.array([k.id for k in mk], dtype=np.int64)
    xy = np.array([(k.pose.position.x, k.pose.position.y) for k in mk], dtype=np.float64)
    return Landmarks(ids, xy=xy)


def slamlog_from_bag(path: str | os.PathLike[str], topics: SlamTopics | None = None) -> SlamLog:
    """A :class:`SlamLog` from a bag's odometry and sightings.

    Plus truth and landmarks when the bag has those topics; see the module docstring for the
    synchronisation by stamp.
    """
    p = Path(path)
    tp = topics or SlamTopics()
    have = bag_topics(p)
    odo = bag_odometry(p, tp.odom)
    if len(odo.stamp) < 2:
        raise InvalidInputError(f"{p}: topic {tp.odom!r} has {len(odo.stamp)} message; need 2")
    ts, ids, z = bag_sightings(p, tp.sightings)
    inside = (ts >= odo.stamp[0]) & (ts <= odo.stamp[-1])
    ts, ids, z = ts[inside], ids[inside], z[inside]
    # a step per distinct stamp; stamps written as integer ns agree to 1 ns
    all_t = np.unique(np.concatenate([odo.stamp, ts]))
    stamp = all_t[np.concatenate([[True], np.diff(all_t) > 1e-9])]
    poses = odo.interpolate(stamp).poses
    step = np.clip(np.searchsorted(stamp, ts - 1e-9), 0, len(stamp) - 1)
    order = np.argsort(step, kind="stable")
    truth = landmarks = None
    if tp.truth in have:
        tr = bag_odometry(p, tp.truth)
        cover = (stamp >= tr.stamp[0] - 1e-9) & (stamp <= tr.stamp[-1] + 1e-9)
        if not cover.all():
            raise DatasetFormatError(
                f"topic {tp.truth!r} covers {tr.stamp[0]:.3f}-{tr.stamp[-1]:.3f} s, the log "
                f"{stamp[0]:.3f}-{stamp[-1]:.3f} s",
                p,
            )
        truth = tr.interpolate(np.clip(stamp, tr.stamp[0], tr.stamp[-1]))
        truth = Trajectory(stamp, truth.poses)
    if tp.landmarks in have:
        landmarks = bag_landmarks(p, tp.landmarks)
    # "source" picks the noise models (slam.run.default_models): the writer's, else generic
    meta: dict = {
        "source": "rosbag",
        "container": "rosbag",
        "bag": str(p),
        "topics": vars(tp).copy(),
    }
    raw = bag_custom_data(p).get(CUSTOM_KEY)
    if raw:
        try:
            extra = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise DatasetFormatError(
                f"custom_data {CUSTOM_KEY!r} is not JSON ({exc.msg})", p / "metadata.yaml"
            ) from None
        if isinstance(extra, dict):
            meta.update({k: extra[k] for k in _META_KEYS if k in extra})
            meta["written_from"] = extra.get("name")
    return SlamLog(
        name=f"bag:{p.name}",
        stamp=stamp,
        odometry=odometry_between(poses),
        meas_step=step[order],
        meas_id=ids[order],
        meas_z=z[order],
        start=poses[0] if truth is None else truth.poses[0],
        truth=truth,
        landmarks=landmarks,
        counters={"sightings_outside_odometry": int((~inside).sum())},
        meta=meta,
    )


def write_slam_bag(
    path: str | os.PathLike[str],
    log: SlamLog,
    topics: SlamTopics | None = None,
    storage: str = "mcap",
) -> Path:
    """Write ``log`` as a ROS 2 bag folder (``mcap`` or ``sqlite3`` storage); returns it.

    Its dead reckoning as odometry, one sightings message per step that has sightings, the truth
    and true landmarks when it has them, and its noise parameters in ``custom_data``.
    """
    tp = topics or SlamTopics()
    w = BagWriter(path, storage)
    T = w.T
    dr = log.dead_reckoning()
    zero_twist = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](
            linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        ),
        covariance=np.zeros(36),
    )

    def odometry(topic: str, traj: Trajectory, frame: str) -> None:
        for t, (x, y, th) in zip(traj.stamp, traj.poses, strict=True):
            msg = T["nav_msgs/msg/Odometry"](
                header=w.header(float(t), frame),
                child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=w.pose(x, y, 0.0, _yaw_quaternion(th)), covariance=np.zeros(36)
                ),
                twist=zero_twist,
            )
            w.add(topic, "nav_msgs/msg/Odometry", float(t), msg)

    odometry(tp.odom, dr, "odom")
    b = log.burst_bounds()
    for k in np.flatnonzero(np.diff(b)):
        sl = slice(b[k], b[k + 1])
        t = float(log.stamp[k])
        msg = T[SIGHTINGS_TYPE](
            header=w.header(t, "base_link"),
            ids=log.meas_id[sl].astype(np.int32),
            ranges=log.meas_z[sl, 0].astype(np.float64),
            bearings=log.meas_z[sl, 1].astype(np.float64),
        )
        w.add(tp.sightings, SIGHTINGS_TYPE, t, msg)
    if log.truth is not None:
        odometry(tp.truth, Trajectory(log.truth.stamp, log.truth.poses[:, :3]), "map")
    if log.landmarks is not None and len(log.landmarks):
        t0 = float(log.stamp[0])
        markers = [
            w.marker(t0, "map", "landmarks", i, 3, (x, y), 0.0, (0.2, 0.2, 0.5), (0.9, 0.3, 0.1, 1))
            for i, (x, y) in zip(log.landmarks.ids, log.landmarks.pos[:, :2], strict=True)
        ]
        w.add(
            tp.landmarks,
            "visualization_msgs/msg/MarkerArray",
            t0,
            T["visualization_msgs/msg/MarkerArray"](markers=markers),
        )
    extra = {k: log.meta[k] for k in _META_KEYS if log.meta.get(k) is not None}
    w.custom_data[CUSTOM_KEY] = json.dumps({"name": log.name, **extra})
    return w.close()
