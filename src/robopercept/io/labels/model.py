"""The format-neutral label model.

One :class:`LabelFrame` per image (boxes in pixels as
:class:`~robopercept.types.Detections`, ignore regions, the image size) and a
:class:`LabelDataset` of frames with its class names.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.types import Detections

__all__ = [
    "FORMATS",
    "LabelDataset",
    "LabelFrame",
    "assign_splits",
    "image_size",
    "read_image_sizes",
    "write_image_sizes",
]

#: label formats that can be read and written
FORMATS = ("kitti", "yolo", "coco", "voc")


def empty_detections() -> Detections:
    return Detections(np.zeros((0, 4)))


@dataclass
class LabelFrame:
    """The labels of one image.

    Attributes
    ----------
    image : str
        The image's file name (``000001.png``); frames are matched to images by its stem.
    size : (width, height) or None
        Image size in px (needed by normalised formats such as YOLO).
    boxes : Detections
        Objects: ``xyxy (N, 4)`` px (continuous coordinates, the image spans
        ``[0, width] x [0, height]``), ``class_id (N,)`` into the dataset's ``classes``,
        optional ``polygon`` (``(K, 2)`` px each) and ``mask``; format-specific attributes in
        ``data`` (KITTI: ``truncated``, ``occluded``, ``alpha``, ``dimensions`` (N, 3) m,
        ``location`` (N, 3) m, ``rotation_y``; COCO: ``iscrowd``; VOC: ``difficult``).
    ignore : ndarray
        ``(K, 4)`` xyxy px regions where detections count neither way (KITTI ``DontCare``,
        COCO ``iscrowd``).
    split : str or None
        The dataset split the frame belongs to (``train``, ``val``, ``test``), when known.
    """

    image: str
    size: tuple[int, int] | None = None
    boxes: Detections = field(default_factory=empty_detections)
    ignore: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    split: str | None = None

    @property
    def stem(self) -> str:
        """The image file name without its extension."""
        return Path(self.image).stem


@dataclass
class LabelDataset:
    """Labelled frames with their class names (``class_id`` i is ``classes[i]``)."""

    frames: list[LabelFrame]
    classes: list[str]
    format: str = ""
    source: Path | None = None

    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self) -> Iterator[LabelFrame]:
        return iter(self.frames)

    def counts(self) -> dict[str, int]:
        """Objects per class name (ignore regions not counted)."""
        ids = np.concatenate([f.boxes.class_id for f in self.frames] or [np.zeros(0, int)])
        return {c: int(np.sum(ids == i)) for i, c in enumerate(self.classes)}

    def remap(self, mapping: Mapping[str, str | None]) -> LabelDataset:
        """Rename classes (``{"Van": "car", "Misc": None}``; None drops the class).

        Classes not in ``mapping`` keep their name; several may map to one name.
        """
        for k in mapping:
            if k not in self.classes:
                raise InvalidInputError(
                    f"class map: {k!r} is not a class of these labels ({', '.join(self.classes)})"
                )
        names = [mapping.get(c, c) for c in self.classes]
        new = list(dict.fromkeys(n for n in names if n is not None))
        lut = np.array([new.index(n) if n is not None else -1 for n in names] + [-1])
        frames = []
        for f in self.frames:
            cid = lut[f.boxes.class_id] if len(f.boxes) else np.zeros(0, int)
            keep = cid >= 0
            b = f.boxes[keep]
            b.class_id = cid[keep].astype(np.int64)
            frames.append(LabelFrame(f.image, f.size, b, f.ignore))
        return LabelDataset(frames, new, self.format, self.source)

    def filter(
        self, max_truncation: float | None = None, max_occlusion: int | None = None
    ) -> tuple[LabelDataset, int]:
        """Drop objects more truncated / occluded than the limits.

        KITTI attributes; objects without them are kept. Returns the dataset and the number dropped; dropped objects
        become ignore regions, so a detector is not punished for finding them.
        """
        frames, dropped = [], 0
        for f in self.frames:
            keep = np.ones(len(f.boxes), bool)
            if max_truncation is not None and "truncated" in f.boxes.data:
                keep &= ~(f.boxes.data["truncated"] > max_truncation)
            if max_occlusion is not None and "occluded" in f.boxes.data:
                keep &= ~(f.boxes.data["occluded"] > max_occlusion)
            dropped += int((~keep).sum())
            ignore = np.vstack([f.ignore, f.boxes.xyxy[~keep]])
            frames.append(LabelFrame(f.image, f.size, f.boxes[keep], ignore))
        return LabelDataset(frames, list(self.classes), self.format, self.source), dropped


def _header_size(head: bytes) -> tuple[int, int] | None:
    """``(width, height)`` from a PNG or baseline/progressive JPEG header, else None."""
    import struct

    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR" and len(head) >= 24:
        w, h = struct.unpack(">II", head[16:24])
        return (int(w), int(h)) if w > 0 and h > 0 else None
    if head[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 9 < len(head):  # walk the JPEG segments to the first start-of-frame
        if head[i] != 0xFF:
            return None
        marker = head[i + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        seg = struct.unpack(">H", head[i + 2 : i + 4])[0]
        if marker in (0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF):
            h, w = struct.unpack(">HH", head[i + 5 : i + 9])
            return (int(w), int(h)) if w > 0 and h > 0 else None
        i += 2 + seg
    return None


def image_size(path: str | os.PathLike[str]) -> tuple[int, int]:
    """``(width, height)`` of an image file (errors name the file).

    Read from the PNG / JPEG header when it has one (a YOLO dataset of 10^5 photos would
    otherwise be decoded just for its sizes), else by decoding the image. Like
    :func:`~robopercept.io.video.read_image`, an EXIF orientation is not applied (checked).
    """
    from robopercept.io.video import read_image

    try:
        with open(path, "rb") as fh:
            size = _header_size(fh.read(1 << 16))
    except OSError:
        size = None
    if size is not None:
        return size
    img, why = read_image(path)
    if img is None:
        raise DatasetFormatError(f"cannot read the image ({why})", Path(path))
    return int(img.shape[1]), int(img.shape[0])


def read_image_sizes(path: Path) -> dict[str, tuple[int, int]]:
    """Read image sizes from an ``image_sizes.csv``.

    ``{stem: (width, height)}`` from an ``image_sizes.csv`` (``frame,width,height,...``) in
    ``path`` or up to two folders above it; ``{}`` when there is none.
    """
    from robopercept.io.csvtable import read_text

    for d in (path, path.parent, path.parent.parent):
        f = d / "image_sizes.csv"
        if f.is_file():
            lines = read_text(f).splitlines()
            out = {}
            for n, r in enumerate(lines[1:], 2):
                c = r.split(",")
                if not r.strip():
                    continue
                try:
                    w, h = int(c[1]), int(c[2])
                except (IndexError, ValueError):
                    raise DatasetFormatError("expected 'frame,width,height,...'", f, n) from None
                if w <= 0 or h <= 0:
                    raise DatasetFormatError(f"expected a positive size, got {w}x{h}", f, n)
                out[c[0].strip()] = (w, h)
            return out
    return {}


def write_image_sizes(ds: LabelDataset, path: Path, frames: list[LabelFrame] | None = None) -> Path:
    """Write the frames' image sizes.

    ``image_sizes.csv`` of the frames (default: all of ``ds``) whose size is known (so
    normalised labels can be read back without their images).
    """
    from robopercept.core.atomic import atomic_write_text

    chosen = ds.frames if frames is None else frames
    rows = [f"{f.stem},{f.size[0]},{f.size[1]}" for f in chosen if f.size is not None]
    return atomic_write_text(path, "frame,width,height\n" + "".join(r + "\n" for r in rows))


def check_box(xyxy: list[float], where: Path, line: int | None = None) -> None:
    v = np.asarray(xyxy, dtype=np.float64)
    if not np.isfinite(v).all() or v[2] < v[0] or v[3] < v[1]:
        raise DatasetFormatError(f"not a box: {v.tolist()}", where, line)


def assign_splits(ds: LabelDataset, val: float = 0.0, test: float = 0.0, seed: int = 0) -> None:
    """Put each frame of ``ds`` in ``train``, ``val`` or ``test`` (in place).

    A frame's split depends on its stem and ``seed`` only (a hash), not on the order or the
    number of frames: adding images to a dataset does not move the others between splits.
    ``val`` and ``test`` are the expected fractions.
    """
    import hashlib

    if not (val >= 0 and test >= 0 and val + test <= 1):
        raise InvalidInputError(
            f"split fractions: expected val, test >= 0 with val + test <= 1, got {val}, {test}"
        )
    for f in ds.frames:
        h = hashlib.sha256(f"{int(seed)}:{f.stem}".encode()).digest()
        u = int.from_bytes(h[:8], "big") / 2**64
        f.split = "test" if u < test else "val" if u < test + val else "train"
