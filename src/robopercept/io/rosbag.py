"""ROS bags in and out.

ROS 1 ``.bag`` and ROS 2 bags (sqlite3 ``.db3`` or ``.mcap`` storage, or their folder with
``metadata.yaml``), through the ``[ros]`` extra (``rosbags``, Apache-2.0).

Reading: :func:`bag_topics` lists what is there; :func:`bag_image_source` turns an image topic
(``sensor_msgs/Image`` or ``CompressedImage``) into an :class:`~robopercept.io.video.ImageSource`
(with its ``CameraInfo`` as the camera); :func:`bag_odometry` (``nav_msgs/Odometry``),
:func:`bag_scans` (``sensor_msgs/LaserScan``), :func:`bag_tf` (``tf2_msgs/TFMessage``) and
:func:`bag_wrench` (``geometry_msgs/WrenchStamped``) return arrays and trajectories. Stamps are
the messages' ``header.stamp`` in seconds (the record time where a message has no header), so
streams are synchronised by stamp, not by order. A missing topic or an unsupported image
encoding raises naming it and listing what the bag holds.

Writing: :func:`write_bag` writes images, camera info, odometry, scans and TF from our types,
so a simulated run becomes a bag any ROS tool (or Foxglove) opens.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.core.extras import require
from robopercept.types import Frame, Trajectory

__all__ = [
    "BAG_SUFFIXES",
    "SIGHTINGS_MSG",
    "SIGHTINGS_TYPE",
    "BagStreams",
    "BagWriter",
    "bag_custom_data",
    "bag_image_source",
    "bag_odometry",
    "bag_scans",
    "bag_tf",
    "bag_topics",
    "bag_wrench",
    "is_bag",
    "laserlog_from_bag",
    "streams_from_laser_log",
    "write_bag",
]

BAG_SUFFIXES = (".bag", ".mcap", ".db3")
SIGHTINGS_TYPE = "robopercept_msgs/msg/LandmarkSightings"
SIGHTINGS_MSG = """\
# Range-bearing sightings of point landmarks from one sensor reading (robopercept).
std_msgs/Header header
int32[] ids        # landmark id of each sighting; -1 when the sensor does not know it
float64[] ranges   # m, from the robot's origin
float64[] bearings # rad, counter-clockwise from the robot's x axis
"""
_ENCODINGS = {  # ROS image encoding -> (numpy dtype, channels, cv2 conversion to BGR or None)
    "bgr8": (np.uint8, 3, None),
    "rgb8": (np.uint8, 3, "RGB2BGR"),
    "bgra8": (np.uint8, 4, "BGRA2BGR"),
    "rgba8": (np.uint8, 4, "RGBA2BGR"),
    "mono8": (np.uint8, 1, None),
    "8UC1": (np.uint8, 1, None),
    "8UC3": (np.uint8, 3, None),
    "mono16": (np.uint16, 1, None),
    "16UC1": (np.uint16, 1, None),
}


def is_bag(path: str | os.PathLike[str]) -> bool:
    """True for a ROS bag file or a ROS 2 bag folder (``metadata.yaml``)."""
    p = Path(path)
    return (p.is_file() and p.suffix.lower() in BAG_SUFFIXES) or (
        p.is_dir() and (p / "metadata.yaml").is_file()
    )


def _typestore() -> Any:
    """The ROS 2 Humble types plus robopercept's own (:data:`SIGHTINGS_MSG`)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg(SIGHTINGS_MSG, SIGHTINGS_TYPE))
    return ts


def _reader(path: Path) -> Any:
    require("rosbags", "ros", "ROS bags")
    from rosbags.highlevel import AnyReader

    p = Path(path)
    if not p.exists():
        raise InvalidInputError(f"{p}: no such bag")
    target = p
    if p.is_file() and p.suffix.lower() in (".mcap", ".db3"):
        target = p.parent if (p.parent / "metadata.yaml").is_file() else p
    try:
        # a bag without type definitions (older ROS 2 sqlite3) is read with these
        r = AnyReader([target], default_typestore=_typestore())
        r.open()
    except Exception as exc:  # rosbags' errors (ReaderError, ...) have no public common base
        raise DatasetFormatError(
            f"cannot open as a ROS bag ({' '.join(str(exc).split())})", p
        ) from None
    return r


def bag_topics(path: str | os.PathLike[str]) -> dict[str, tuple[str, int]]:
    """``{topic: (message type, message count)}`` of a bag."""
    r = _reader(Path(path))
    try:
        return {t: (i.msgtype, i.msgcount) for t, i in r.topics.items()}
    finally:
        r.close()


def bag_custom_data(path: str | os.PathLike[str]) -> dict[str, str]:
    """The ``custom_data`` of a ROS 2 bag folder's ``metadata.yaml``.

    ``{}`` for ROS 1 bags and bare storage files, which have none.
    """
    require("rosbags", "ros", "ROS bags")
    from rosbags.rosbag2 import Reader

    p = Path(path)
    folder = p if p.is_dir() else p.parent
    if not (folder / "metadata.yaml").is_file() or (p.is_file() and p.suffix == ".bag"):
        return {}
    try:
        with Reader(folder) as r:  # rosbags 0.11 exposes custom_data only on the storage
            meta = getattr(getattr(r, "storage", None), "metadata", None)
            return dict(getattr(meta, "custom", None) or {})
    except Exception as exc:  # rosbags' ReaderError and friends share no public base
        raise DatasetFormatError(
            f"cannot read the bag's metadata ({' '.join(str(exc).split())})", folder
        ) from None


def _connections(r: Any, path: Path, topic: str, types: Sequence[str]) -> list[Any]:
    conns = [c for c in r.connections if c.topic == topic]
    if not conns:
        have = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(r.topics.items())) or "none"
        raise InvalidInputError(f"{path}: no topic {topic!r}; the bag has: {have}")
    bad = [c.msgtype for c in conns if c.msgtype not in types]
    if bad:
        raise InvalidInputError(
            f"{path}: topic {topic!r} is {bad[0]}, expected {' or '.join(types)}"
        )
    return conns


def _stamp(msg: Any, t_ns: int) -> float:
    h = getattr(msg, "header", None)
    if h is not None:
        return float(h.stamp.sec) + 1e-9 * float(h.stamp.nanosec)
    return 1e-9 * t_ns


def _messages(path: Path, topic: str, types: Sequence[str]) -> Iterator[tuple[float, Any]]:
    r = _reader(path)
    try:
        conns = _connections(r, path, topic, types)
        for conn, t_ns, raw in r.messages(connections=conns):
            try:
                msg = r.deserialize(raw, conn.msgtype)
            except Exception as exc:  # a damaged message: name the topic and time
                raise DatasetFormatError(
                    f"topic {topic!r}: cannot decode the message at {t_ns * 1e-9:.3f} s ({exc})",
                    path,
                ) from None
            yield _stamp(msg, t_ns), msg
    finally:
        r.close()


def _record_times(path: Path, topic: str, types: Sequence[str]) -> np.ndarray:
    """Record times (s) of a topic's messages, without decoding them (for the frame rate)."""
    r = _reader(path)
    try:
        conns = _connections(r, path, topic, types)
        return np.array([t_ns * 1e-9 for _, t_ns, _ in r.messages(connections=conns)])
    finally:
        r.close()


def _image(msg: Any, msgtype: str) -> np.ndarray:
    import cv2

    if msgtype.endswith("CompressedImage"):
        img = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError(f"undecodable {msg.format!r} image")
        return img
    enc = msg.encoding
    if enc not in _ENCODINGS:
        raise ValueError(f"unsupported encoding {enc!r} (supported: {', '.join(_ENCODINGS)})")
    dtype, ch, conv = _ENCODINGS[enc]
    itemsize = np.dtype(dtype).itemsize
    row = msg.width * ch * itemsize
    buf = np.frombuffer(bytes(msg.data), np.uint8)
    if msg.step < row or len(buf) < msg.step * msg.height:
        raise ValueError(
            f"data of {len(buf)} bytes for {msg.width}x{msg.height} {enc} (step {msg.step})"
        )
    rows = buf[: msg.step * msg.height].reshape(msg.height, msg.step)[:, :row]
    img = rows.copy().view(dtype)
    if msg.is_bigendian and itemsize > 1:
        img = img.byteswap()
    img = img.reshape(msg.height, msg.width, ch) if ch > 1 else img.reshape(msg.height, msg.width)
    return cv2.cvtColor(img, getattr(cv2, f"COLOR_{conv}")) if conv else img


def _camera_info(path: Path, topic: str) -> Any:
    from robopercept.camera import PinholeCamera

    for _, msg in _messages(path, topic, ("sensor_msgs/msg/CameraInfo", "sensor_msgs/CameraInfo")):
        K = np.asarray(msg.k if hasattr(msg, "k") else msg.K, dtype=np.float64).reshape(3, 3)
        D = np.asarray(msg.d if hasattr(msg, "d") else msg.D, dtype=np.float64)
        return PinholeCamera(
            K, D[:5] if len(D) >= 4 else np.zeros(5), (int(msg.width), int(msg.height)), name=topic
        )
    raise InvalidInputError(f"{path}: topic {topic!r} holds no CameraInfo message")


def bag_image_source(
    path: str | os.PathLike[str], topic: str, camera_info: str | None = None
) -> Any:
    """An :class:`~robopercept.io.video.ImageSource` over the images of ``topic``.

    ``camera_info`` names the ``CameraInfo`` topic (default: ``camera_info`` beside the image
    topic, when the bag has it). Frames carry the header stamp (s) and ``frame_id``
    ``<topic>@<stamp>``; a message that cannot be decoded is skipped and named in ``bad``.
    """
    from robopercept.io.video import ImageSource

    p = Path(path)
    topics = bag_topics(p)
    types = (
        "sensor_msgs/msg/Image",
        "sensor_msgs/msg/CompressedImage",
        "sensor_msgs/Image",
        "sensor_msgs/CompressedImage",
    )
    if topic not in topics:
        have = ", ".join(f"{t} ({m})" for t, (m, _) in sorted(topics.items())) or "none"
        raise InvalidInputError(f"{p}: no topic {topic!r}; the bag has: {have}")
    msgtype, count = topics[topic]
    if msgtype not in types:
        raise InvalidInputError(f"{p}: topic {topic!r} is {msgtype}, not an image topic")
    if camera_info is None:
        sibling = topic.rsplit("/", 1)[0] + "/camera_info"
        camera_info = sibling if sibling in topics else None
    cam = _camera_info(p, camera_info) if camera_info else None
    stamps = _record_times(p, topic, types) if count > 1 else np.zeros(1)
    rate = (
        float(1.0 / np.median(np.diff(stamps)))
        if len(stamps) > 1 and np.median(np.diff(stamps)) > 0
        else 30.0
    )

    def frames(src: ImageSource) -> Iterator[Frame]:
        for k, (t, msg) in enumerate(_messages(p, topic, types), 1):
            label = f"{topic}@{t:.6f}"
            try:
                img = _image(msg, msgtype)
            except ValueError as exc:
                src.bad.append((label, str(exc)))
                continue
            c = cam if cam is not None and tuple(cam.size) == (img.shape[1], img.shape[0]) else None
            yield Frame(img, t, label, c, k)

    return ImageSource(f"{p.name}:{topic}", "bag", count, rate, frames, camera=cam)


def bag_odometry(path: str | os.PathLike[str], topic: str) -> Trajectory:
    """``nav_msgs/Odometry`` as a planar trajectory ``(x, y, yaw)`` with stamps in s."""
    rows = []
    for t, m in _messages(Path(path), topic, ("nav_msgs/msg/Odometry", "nav_msgs/Odometry")):
        q, pos = m.pose.pose.orientation, m.pose.pose.position
        yaw = np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
        rows.append((t, pos.x, pos.y, yaw))
    return _trajectory(rows, path, topic)


def _trajectory(
    rows: list[tuple[float, ...]], path: str | os.PathLike[str], topic: str
) -> Trajectory:
    if not rows:
        raise InvalidInputError(f"{path}: topic {topic!r} holds no message")
    a = np.array(rows, dtype=np.float64)
    a = a[np.argsort(a[:, 0], kind="stable")]
    keep = np.concatenate([[True], np.diff(a[:, 0]) > 0])  # one pose per stamp
    if not np.isfinite(a).all():
        raise DatasetFormatError(f"topic {topic!r}: non-finite pose", Path(path))
    return Trajectory(a[keep, 0], a[keep, 1:])


def bag_tf(path: str | os.PathLike[str], parent: str, child: str, topic: str = "/tf") -> Trajectory:
    """The ``parent -> child`` transform of ``tf2_msgs/TFMessage`` over time.

    A TUM-style trajectory ``(tx, ty, tz, qx, qy, qz, qw)``.
    """
    rows = []
    for _, m in _messages(Path(path), topic, ("tf2_msgs/msg/TFMessage", "tf2_msgs/TFMessage")):
        for tr in m.transforms:
            if tr.header.frame_id.lstrip("/") == parent.lstrip("/") and tr.child_frame_id.lstrip(
                "/"
            ) == child.lstrip("/"):
                t, r = tr.transform.translation, tr.transform.rotation
                s = float(tr.header.stamp.sec) + 1e-9 * float(tr.header.stamp.nanosec)
                rows.append((s, t.x, t.y, t.z, r.x, r.y, r.z, r.w))
    if not rows:
        raise InvalidInputError(f"{path}: no {parent} -> {child} transform on {topic!r}")
    return _trajectory(rows, path, topic)


@dataclass
class BagScans:
    """Laser scans of one topic.

    ``stamp (T,)`` s, ``ranges (T, B)`` m (NaN: no return), ``angles (B,)`` rad,
    ``range_max`` m.
    """

    stamp: np.ndarray
    ranges: np.ndarray
    angles: np.ndarray
    range_max: float


def bag_scans(path: str | os.PathLike[str], topic: str) -> BagScans:
    """``sensor_msgs/LaserScan`` messages (all with the same beam count) as arrays."""
    st, rg, angles, rmax = [], [], None, 0.0
    for t, m in _messages(
        Path(path), topic, ("sensor_msgs/msg/LaserScan", "sensor_msgs/LaserScan")
    ):
        r = np.asarray(m.ranges, dtype=np.float64)
        a = m.angle_min + m.angle_increment * np.arange(len(r))
        if angles is None:
            angles, rmax = a, float(m.range_max)
        elif len(a) != len(angles):
            raise DatasetFormatError(
                f"topic {topic!r}: a scan at {t:.3f} s has {len(a)} beams, the first had {len(angles)}",
                Path(path),
            )
        r[~np.isfinite(r) | (r < m.range_min) | (r > m.range_max)] = np.nan
        st.append(t)
        rg.append(r)
    if angles is None:
        raise InvalidInputError(f"{path}: topic {topic!r} holds no message")
    return BagScans(np.array(st), np.array(rg), angles, rmax)


WRENCH_TYPES = ("geometry_msgs/msg/WrenchStamped", "geometry_msgs/WrenchStamped")


def bag_wrench(path: str | os.PathLike[str], topic: str | None = None) -> np.ndarray:
    """``geometry_msgs/WrenchStamped`` as ``(T, 7)``: stamp s, force N (3), torque N m (3).

    ``topic`` may be left out when the bag has exactly one ``WrenchStamped`` topic.
    """
    if topic is None:
        have = bag_topics(path)
        found = sorted(t for t, (m, _) in have.items() if m in WRENCH_TYPES)
        if len(found) != 1:
            listing = ", ".join(f"{t} ({m})" for t, (m, _) in sorted(have.items())) or "none"
            raise InvalidInputError(
                f"{path}: {len(found)} WrenchStamped topics, give --topic (the bag has: {listing})"
            )
        topic = found[0]
    rows = []
    for t, m in _messages(Path(path), topic, WRENCH_TYPES):
        f, q = m.wrench.force, m.wrench.torque
        rows.append((t, f.x, f.y, f.z, q.x, q.y, q.z))
    if not rows:
        raise InvalidInputError(f"{path}: topic {topic!r} holds no message")
    return np.array(rows, dtype=np.float64)


@dataclass
class BagStreams:
    """What :func:`write_bag` writes, each optional.

    ``images`` (list of (stamp s, BGR or grey uint8 image)), ``camera`` (a PinholeCamera for
    ``CameraInfo``), ``odometry`` (a planar Trajectory), ``scans`` (BagScans), ``wrench``
    (``(T, 7)`` as :func:`bag_wrench` returns), topic and frame names.
    """

    images: list[tuple[float, np.ndarray]] = field(default_factory=list)
    camera: Any = None
    odometry: Trajectory | None = None
    scans: BagScans | None = None
    wrench: np.ndarray | None = None
    image_topic: str = "/camera/image_raw"
    odom_topic: str = "/odom"
    scan_topic: str = "/scan"
    wrench_topic: str = "/wrench"
    base_frame: str = "base_link"
    odom_frame: str = "odom"
    camera_frame: str = "camera"


def _ns(t: float) -> int:
    """Seconds as integer nanoseconds."""
    return int(np.rint(float(t) * 1e9))


class BagWriter:
    """Messages collected by topic and written in stamp order to a ROS 2 bag folder.

    ``add(topic, msgtype, t, msg)`` with messages built from ``writer.T`` (the ROS 2 Humble
    types and :data:`SIGHTINGS_TYPE`) and ``writer.header(t, frame)``; ``custom_data`` (str to
    str) goes to ``metadata.yaml``; on leaving the ``with`` block (or ``close()``) the
    bag is written into a hidden sibling and moved into place, so no half bag is ever seen.
    """

    def __init__(self, path: str | os.PathLike[str], storage: str = "mcap") -> None:
        require("rosbags", "ros", "ROS bags")
        if storage not in ("mcap", "sqlite3"):
            raise InvalidInputError(f"storage: expected mcap or sqlite3, got {storage!r}")
        self.path, self.storage = Path(path), storage
        if self.path.exists():
            raise InvalidInputError(f"{self.path}: exists; a bag is never overwritten")
        self.ts = _typestore()
        self.T = self.ts.types
        self._msgs: list[tuple[int, int, str, str, Any]] = []
        self.custom_data: dict[str, str] = {}  # metadata.yaml's custom_data

    def header(self, t: float, frame: str) -> Any:
        """A ``std_msgs/Header`` at ``t`` s in ``frame``."""
        sec = int(np.floor(t))
        stamp = self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=_ns(t - sec) % 1_000_000_000)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def add(self, topic: str, msgtype: str, t: float, msg: Any) -> None:
        """Queue ``msg`` (of ROS 2 type ``msgtype``) on ``topic`` at record time ``t`` s."""
        self._msgs.append((_ns(t), len(self._msgs), topic, msgtype, msg))

    def laser_scan(
        self,
        topic: str,
        t: float,
        ranges: np.ndarray,
        angles: np.ndarray,
        range_max: float,
        frame: str = "laser",
    ) -> None:
        """Queue a ``sensor_msgs/LaserScan`` on ``topic`` at ``t`` s.

        ``ranges`` in m (NaN: no return, written +inf) at evenly spaced ``angles`` (rad,
        increasing).
        """
        a = np.asarray(angles, dtype=np.float64)
        r = np.asarray(ranges, dtype=np.float64)
        msg = self.T["sensor_msgs/msg/LaserScan"](
            header=self.header(float(t), frame),
            angle_min=float(a[0]),
            angle_max=float(a[-1]),
            angle_increment=float(np.median(np.diff(a))) if len(a) > 1 else 0.0,
            time_increment=0.0,
            scan_time=0.0,
            range_min=0.0,
            range_max=float(range_max),
            ranges=np.where(np.isfinite(r), r, np.inf).astype(np.float32),
            intensities=np.zeros(0, np.float32),
        )
        self.add(topic, "sensor_msgs/msg/LaserScan", float(t), msg)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: object, *_: object) -> None:
        if exc_type is None:
            self.close()

    def close(self) -> Path:
        """Write the bag; returns its folder."""
        import shutil

        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        p = self.path
        stage = p.with_name(f".{p.name}.partial")
        if stage.exists():
            shutil.rmtree(stage)
        stage.mkdir(parents=True)
        tmp = stage / p.name  # the storage file is named after this folder
        conns: dict[str, Any] = {}
        with Writer(tmp, version=8, storage_plugin=plugin) as w:
            for k, v in self.custom_data.items():
                w.set_custom_data(k, v)
            for t_ns, _, topic, msgtype, msg in sorted(self._msgs, key=lambda m: m[:2]):
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=self.ts)
                w.write(conns[topic], t_ns, self.ts.serialize_cdr(msg, msgtype))
        os.rename(tmp, p)
        shutil.rmtree(stage, ignore_errors=True)
        return p

    def marker(
        self,
        t: float,
        frame: str,
        ns: str,
        marker_id: int,
        shape: int,
        xy: tuple[float, float],
        yaw: float,
        scale: Sequence[float],
        rgba: Sequence[float],
        text: str = "",
    ) -> Any:
        """A ``visualization_msgs/Marker`` (ADD) at ``xy`` (m, z = 0) turned by ``yaw`` (rad).

        ``shape`` is the ROS marker type (2 sphere, 3 cylinder, ...), ``scale`` its full axes (m),
        ``rgba`` in 0..1.
        """
        T = self.T
        q = (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))
        return T["visualization_msgs/msg/Marker"](
            header=self.header(t, frame),
            ns=ns,
            id=int(marker_id),
            type=int(shape),
            action=0,
            pose=self.pose(xy[0], xy[1], 0.0, q),
            scale=T["geometry_msgs/msg/Vector3"](
                x=float(scale[0]), y=float(scale[1]), z=float(scale[2])
            ),
            color=T["std_msgs/msg/ColorRGBA"](
                r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3])
            ),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False,
            points=[],
            colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](
                header=self.header(t, ""), format="", data=np.zeros(0, np.uint8)
            ),
            uv_coordinates=[],
            text=text,
            mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
            mesh_use_embedded_materials=False,
        )

    def pose(self, x: float, y: float, z: float, q: Sequence[float]) -> Any:
        """A ``geometry_msgs/Pose`` from a position and a quaternion ``(qx, qy, qz, qw)``."""
        T = self.T
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
            orientation=T["geometry_msgs/msg/Quaternion"](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
            ),
        )


def _yaw_quaternion(th: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(th / 2)), float(np.cos(th / 2)))


def write_bag(path: str | os.PathLike[str], streams: BagStreams, storage: str = "mcap") -> Path:
    """Write a ROS 2 bag folder ``path`` (``mcap`` or ``sqlite3`` storage).

    Images, the camera info beside them, odometry plus its ``odom -> base_link`` TF, and laser
    scans; written to a hidden sibling and moved into place when complete.
    """
    s = streams
    w = BagWriter(path, storage)
    T = w.T
    for t, img in s.images:
        bgr = img if img.ndim == 3 else img[..., None]
        msg = T["sensor_msgs/msg/Image"](
            header=w.header(t, s.camera_frame),
            height=img.shape[0],
            width=img.shape[1],
            encoding="bgr8" if img.ndim == 3 else "mono8",
            is_bigendian=0,
            step=img.shape[1] * bgr.shape[2],
            data=np.ascontiguousarray(bgr).reshape(-1),
        )
        w.add(s.image_topic, "sensor_msgs/msg/Image", t, msg)
    if s.images and s.camera is not None:
        cam = s.camera
        K = np.asarray(cam.K, dtype=np.float64)
        roi = T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        for t, _ in s.images:
            msg = T["sensor_msgs/msg/CameraInfo"](
                header=w.header(t, s.camera_frame),
                height=int(cam.size[1]),
                width=int(cam.size[0]),
                distortion_model="plumb_bob",
                d=np.asarray(cam.dist, dtype=np.float64),
                k=K.reshape(-1),
                r=np.eye(3).reshape(-1),
                p=np.hstack([K, np.zeros((3, 1))]).reshape(-1),
                binning_x=0,
                binning_y=0,
                roi=roi,
            )
            w.add(
                s.image_topic.rsplit("/", 1)[0] + "/camera_info",
                "sensor_msgs/msg/CameraInfo",
                t,
                msg,
            )
    if s.odometry is not None:
        V = T["geometry_msgs/msg/Vector3"]
        zero = T["geometry_msgs/msg/Twist"](
            linear=V(x=0.0, y=0.0, z=0.0), angular=V(x=0.0, y=0.0, z=0.0)
        )
        for t, (x, y, th) in zip(s.odometry.stamp, s.odometry.poses, strict=True):
            q = _yaw_quaternion(th)
            msg = T["nav_msgs/msg/Odometry"](
                header=w.header(float(t), s.odom_frame),
                child_frame_id=s.base_frame,
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=w.pose(x, y, 0.0, q), covariance=np.zeros(36)
                ),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=zero, covariance=np.zeros(36)
                ),
            )
            w.add(s.odom_topic, "nav_msgs/msg/Odometry", float(t), msg)
            _add_tf(w, float(t), s.odom_frame, s.base_frame, (x, y, 0.0), q)
    if s.scans is not None:
        for t, r in zip(s.scans.stamp, s.scans.ranges, strict=True):
            w.laser_scan(s.scan_topic, float(t), r, s.scans.angles, s.scans.range_max)
    if s.wrench is not None:
        wr = np.asarray(s.wrench, dtype=np.float64)
        if wr.ndim != 2 or wr.shape[1] != 7:
            raise InvalidInputError(f"wrench: expected (T, 7) rows, got shape {wr.shape}")
        V = T["geometry_msgs/msg/Vector3"]
        for t, fx, fy, fz, tx, ty, tz in wr.tolist():
            msg = T["geometry_msgs/msg/WrenchStamped"](
                header=w.header(t, s.base_frame),
                wrench=T["geometry_msgs/msg/Wrench"](
                    force=V(x=fx, y=fy, z=fz), torque=V(x=tx, y=ty, z=tz)
                ),
            )
            w.add(s.wrench_topic, "geometry_msgs/msg/WrenchStamped", t, msg)
    return w.close()


def _add_tf(
    w: BagWriter, t: float, parent: str, child: str, xyz: Sequence[float], q: Sequence[float]
) -> None:
    T = w.T
    tf = T["geometry_msgs/msg/TransformStamped"](
        header=w.header(t, parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](
                x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])
            ),
            rotation=T["geometry_msgs/msg/Quaternion"](
                x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
            ),
        ),
    )
    w.add("/tf", "tf2_msgs/msg/TFMessage", t, T["tf2_msgs/msg/TFMessage"](transforms=[tf]))


def laserlog_from_bag(
    path: str | os.PathLike[str], scan_topic: str = "/scan", odom_topic: str = "/odom"
) -> Any:
    """A laser log (:class:`~robopercept.io.carmen.LaserLog`) from a bag's scans and odometry.

    Each scan gets the odometry pose interpolated at its stamp (both as ``laser_poses`` and
    ``odom_poses``: a bag has no corrected poses); scans outside the odometry's time span are
    dropped and counted in ``skipped``; no-return beams read ``max_range`` (CARMEN's rule).
    """
    from robopercept.io.carmen import LaserLog

    p = Path(path)
    scans = bag_scans(p, scan_topic)
    odo = bag_odometry(p, odom_topic)
    inside = (scans.stamp >= odo.stamp[0]) & (scans.stamp <= odo.stamp[-1])
    if not inside.any():
        raise InvalidInputError(
            f"{p}: no scan of {scan_topic!r} lies within the odometry of {odom_topic!r} "
            f"({odo.stamp[0]:.3f}-{odo.stamp[-1]:.3f} s)"
        )
    t = scans.stamp[inside]
    poses = odo.interpolate(t).poses
    r = scans.ranges[inside]
    ranges = np.where(np.isfinite(r), r, scans.range_max).astype(np.float32)
    odom = np.column_stack([odo.stamp, odo.poses])
    log = LaserLog(p, t, scans.angles, ranges, poses.copy(), poses.copy(), odom, scans.range_max)
    log.skipped = int((~inside).sum())
    return log


def streams_from_laser_log(log: Any) -> BagStreams:
    """The scans and odometry of a :class:`~robopercept.io.carmen.LaserLog` as bag streams."""
    r = np.asarray(log.ranges, dtype=np.float64)
    r = np.where(r >= log.max_range, np.nan, r)
    order = np.argsort(log.stamps, kind="stable")
    keep = order[np.concatenate([[True], np.diff(log.stamps[order]) > 0])]
    return BagStreams(
        odometry=Trajectory(log.stamps[keep], log.odom_poses[keep]),
        scans=BagScans(log.stamps[keep], r[keep], np.asarray(log.angles), float(log.max_range)),
    )
