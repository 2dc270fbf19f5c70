"""KITTI object labels (``label_2/<frame>.txt``) and calibration (``calib/<frame>.txt``).

A label line has 15 fields, ``type truncated occluded alpha left top right bottom height width
length x y z rotation_y`` (16 with a detection ``score``); boxes are pixel corners. ``DontCare``
rows become ignore regions. Written with KITTI's own precision (two decimals), so a KITTI file
read and written back is byte-identical.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_text
from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.io.csvtable import read_text
from robopercept.io.labels.model import (
    LabelDataset,
    LabelFrame,
    check_box,
    image_size,
    read_image_sizes,
)
from robopercept.types import Detections, Trajectory

__all__ = [
    "KITTI_CLASSES",
    "KittiTracklet",
    "read_kitti",
    "read_kitti_calib",
    "read_kitti_tracklets",
    "write_kitti",
]

#: KITTI's object types (``DontCare`` is the ignore region, not a class)
KITTI_CLASSES = ("Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc")
_IMAGE_EXT = (".png", ".jpg", ".jpeg")


def _layout(path: Path) -> tuple[Path, Path | None]:
    """(label folder, image folder or None) of a KITTI ``training`` folder or a label folder."""
    for base in (path, path / "training"):
        if (base / "label_2").is_dir():
            img = base / "image_2"
            return base / "label_2", img if img.is_dir() else None
    if any(path.glob("*.txt")):
        return path, None
    raise InvalidInputError(f"{path}: no KITTI label_2/ folder or label .txt files in it")


def read_kitti(
    path: str | os.PathLike[str], images: str | os.PathLike[str] | None = None
) -> LabelDataset:
    """Read KITTI labels.

    From a ``training`` folder (``label_2/``, ``image_2/``), its parent, or a
    folder of label ``.txt`` files. Image sizes come from ``images`` (default ``image_2/``),
    else from an ``image_sizes.csv`` (``frame,width,height``) beside the labels, else unknown.
    """
    labels, img_dir = _layout(Path(path))
    img_dir = Path(images) if images is not None else img_dir
    sizes = read_image_sizes(labels.parent)
    classes = list(KITTI_CLASSES)
    frames = []
    for f in sorted(labels.glob("*.txt")):
        boxes, cls, attrs, ignore = [], [], [], []
        for n, line in enumerate(read_text(f).splitlines(), 1):
            p = line.split()
            if not p:
                continue
            if len(p) not in (15, 16):
                raise DatasetFormatError(
                    f"expected 15 fields (16 with a score), got {len(p)}", f, n
                )
            try:
                v = [float(x) for x in p[1:]]
            except ValueError:
                raise DatasetFormatError(f"not a number in {line.strip()[:80]!r}", f, n) from None
            check_box(v[3:7], f, n)
            if p[0] == "DontCare":
                ignore.append(v[3:7])
                continue
            if p[0] not in classes:
                classes.append(p[0])  # a user's own type: kept, after KITTI's
            boxes.append(v[3:7])
            cls.append(classes.index(p[0]))
            attrs.append(v[:3] + v[7:14] + ([v[14]] if len(v) > 14 else [np.nan]))
        a = np.array(attrs, dtype=np.float64).reshape(-1, 11)
        det = Detections(
            np.array(boxes).reshape(-1, 4),
            score=np.where(np.isnan(a[:, 10]), 1.0, a[:, 10]),
            class_id=np.array(cls, dtype=np.int64),
            data={
                "truncated": a[:, 0],
                "occluded": a[:, 1].astype(np.int64),
                "alpha": a[:, 2],
                "dimensions": a[:, 3:6],
                "location": a[:, 6:9],
                "rotation_y": a[:, 9],
            },
        )
        name = f.stem + ".png"
        size = None
        if img_dir is not None:
            img = next(
                (img_dir / (f.stem + e) for e in _IMAGE_EXT if (img_dir / (f.stem + e)).is_file()),
                None,
            )
            if img is not None:
                name, size = img.name, image_size(img)
        size = size or sizes.get(f.stem)
        frames.append(LabelFrame(name, size, det, np.array(ignore).reshape(-1, 4)))
    if not frames:
        raise InvalidInputError(f"{labels}: no label .txt files")
    return LabelDataset(frames, classes, "kitti", Path(path))


def _fmt(x: float) -> str:
    return f"{x:.2f}"


def write_kitti(ds: LabelDataset, out: str | os.PathLike[str]) -> list[Path]:
    """Write ``out/label_2/<stem>.txt`` per frame.

    Attributes a source format lacks get KITTI's
    placeholders (truncated 0, occluded 3 = unknown, alpha -10, size -1, location -1000,
    rotation -10), as its ``DontCare`` rows carry.
    """
    d = Path(out) / "label_2"
    written = []
    for f in ds.frames:
        b = f.boxes
        n = len(b)

        def col(key: str, default: float, width: int = 1, b: Detections = b) -> np.ndarray:
            v = b.data.get(key)
            k = len(b)
            return (
                np.full((k, width), default)
                if v is None
                else np.asarray(v, float).reshape(k, width)
            )

        tr, oc, al = col("truncated", 0.0), col("occluded", 3), col("alpha", -10.0)
        dim, loc, ry = (
            col("dimensions", -1.0, 3),
            col("location", -1000.0, 3),
            col("rotation_y", -10.0),
        )
        lines = []
        for i in range(n):
            name = ds.classes[int(b.class_id[i])].replace(" ", "_")
            vals = [tr[i, 0]], [al[i, 0], *b.xyxy[i], *dim[i], *loc[i], ry[i, 0]]
            lines.append(
                f"{name} {_fmt(vals[0][0])} {int(oc[i, 0])} " + " ".join(_fmt(x) for x in vals[1])
            )
        for r in f.ignore:
            lines.append(
                "DontCare -1 -1 -10 "
                + " ".join(_fmt(x) for x in r)
                + " -1 -1 -1 -1000 -1000 -1000 -10"
            )
        written.append(atomic_write_text(d / f"{f.stem}.txt", "".join(x + "\n" for x in lines)))
    return written


def read_kitti_calib(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a KITTI calibration file.

    A KITTI ``calib`` file as ``{key: matrix}`` (``P0``-``P3`` (3, 4), ``R0_rect`` (3, 3),
    ``Tr_velo_to_cam``, ``Tr_imu_to_velo`` (3, 4)); ``P2`` belongs to ``image_2``.
    """
    p = Path(path)
    out: dict[str, np.ndarray] = {}
    for n, line in enumerate(read_text(p).splitlines(), 1):
        if not line.strip():
            continue
        key, sep, rest = line.partition(":")
        try:
            v = np.array([float(x) for x in rest.split()])
        except ValueError:
            raise DatasetFormatError(f"not a number in {line.strip()[:80]!r}", p, n) from None
        if not sep or len(v) not in (9, 12) or not np.isfinite(v).all():
            raise DatasetFormatError(
                f"expected 'KEY: 9 or 12 numbers', got {line.strip()[:80]!r}", p, n
            )
        out[key.strip()] = v.reshape(3, -1)
    if "P2" not in out:
        raise DatasetFormatError("no P2 (the left colour camera's projection)", p)
    return out


@dataclass
class KittiTracklet:
    """One object of a KITTI raw ``tracklet_labels.xml``.

    Attributes
    ----------
    object_type : str
        ``Car``, ``Pedestrian``, ...
    size : (3,) float
        Height, width, length in m.
    first_frame : int
        The frame of its first pose (0-based).
    trajectory : Trajectory
        Its box centre's pose per frame in the Velodyne frame: ``(tx, ty, tz, qx, qy, qz, qw)``
        (the file's ``rx, ry, rz`` Euler angles, ``rz`` the yaw); stamps are the frames' times
        (``frame / 10`` s, KITTI's 10 Hz, unless ``stamps`` are given).
    truncation, occlusion : (T,) int
        Per pose: KITTI's truncation state (0 in image, 1 truncated, 2 outside, 99 ignore)
        and occlusion (0 visible, 1 partly, 2 fully).
    """

    object_type: str
    size: np.ndarray
    first_frame: int
    trajectory: Trajectory
    truncation: np.ndarray
    occlusion: np.ndarray


_POSE_FIELDS = ("tx", "ty", "tz", "rx", "ry", "rz", "truncation", "occlusion")


def read_kitti_tracklets(
    path: str | os.PathLike[str], stamps: np.ndarray | None = None
) -> list[KittiTracklet]:
    """Read a KITTI raw ``tracklet_labels.xml`` (Boost serialisation XML) into tracklets.

    ``stamps (F,)`` s, when given (e.g. from the drive's ``timestamps.txt``), time the frames;
    else frame ``k`` is at ``k / 10`` s. Counts that disagree with the items, missing fields
    and non-numbers raise :class:`DatasetFormatError` naming the file and the tracklet.
    """
    import defusedxml.ElementTree as ET  # untrusted XML: no entity expansion
    from scipy.spatial.transform import Rotation

    p = Path(path)
    try:
        root = ET.fromstring(p.read_bytes())
    except OSError as exc:
        raise DatasetFormatError(f"cannot read ({exc.strerror})", p) from None
    except Exception as exc:  # defusedxml/expat errors share no narrower base
        raise DatasetFormatError(f"not valid XML ({' '.join(str(exc).split())})", p) from None
    node = root.find("tracklets") if root.tag != "tracklets" else root
    if node is None:
        raise DatasetFormatError("no <tracklets> element", p)
    items = node.findall("item")
    declared = node.findtext("count")
    if declared is None or not declared.strip().isdigit() or int(declared) != len(items):
        raise DatasetFormatError(f"<count> {declared!r} but {len(items)} tracklet items", p)
    out = []
    for k, it in enumerate(items):
        where = f"tracklet {k}"
        try:
            kind = (it.findtext("objectType") or "").strip()
            size = np.array([float(it.findtext(t)) for t in ("h", "w", "l")])  # type: ignore[arg-type]
            first = int(it.findtext("first_frame"))  # type: ignore[arg-type]
            poses_node = it.find("poses")
            pitems = poses_node.findall("item") if poses_node is not None else []
            n = int(poses_node.findtext("count")) if poses_node is not None else -1  # type: ignore[arg-type]
            rows = np.array([[float(q.findtext(f)) for f in _POSE_FIELDS] for q in pitems])  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise DatasetFormatError(f"{where}: a missing or non-numeric field", p) from None
        if not kind or n != len(pitems) or n == 0:
            raise DatasetFormatError(
                f"{where}: objectType {kind!r}, <count> {n} for {len(pitems)} poses", p
            )
        if not np.isfinite(rows).all() or not np.isfinite(size).all() or first < 0:
            raise DatasetFormatError(
                f"{where}: non-finite pose or size, or a negative first_frame", p
            )
        frames = first + np.arange(n)
        if stamps is not None:
            if frames[-1] >= len(stamps):
                raise DatasetFormatError(
                    f"{where}: frame {frames[-1]} beyond the {len(stamps)} stamps", p
                )
            t = np.asarray(stamps, dtype=np.float64)[frames]
        else:
            t = frames / 10.0
        q = Rotation.from_euler("xyz", rows[:, 3:6]).as_quat()  # (x, y, z, w)
        traj = Trajectory(t, np.column_stack([rows[:, :3], q]))
        out.append(
            KittiTracklet(
                kind, size, first, traj, rows[:, 6].astype(np.int64), rows[:, 7].astype(np.int64)
            )
        )
    return out
