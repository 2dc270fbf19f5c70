"""``open_source``: the one way in for images (DESIGN.md section 8).

A source is a video file, a folder of photos, a glob pattern, a camera index or a
MOTChallenge sequence folder. Iterating it yields :class:`~robopercept.types.Frame`s:

- folder / glob / MOTChallenge: one frame per image file, sorted naturally (``img2`` before
  ``img10``), each at its own size, ``frame_id`` = the file name, ``index`` = its 1-based
  position among the files (so MOTChallenge ``det.txt`` frame numbers line up even when a
  file is unreadable);
- video / camera: ``frame_id`` = ``frame_000001`` ..., ``index`` 1-based.

Unreadable images, undecodable video frames and non-regular files (FIFOs, sockets) are never
silently dropped: they are skipped, counted and named in :attr:`ImageSource.bad`. Files are read
as bytes and decoded in memory, so any file name works (including names that are not valid
UTF-8).
"""

from __future__ import annotations

import glob as _glob
import os
import re
import stat
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.types import Frame

if TYPE_CHECKING:
    from robopercept.io.motchallenge import MotTable

__all__ = ["IMAGE_EXT", "VIDEO_EXT", "ImageSource", "natural_key", "open_source", "read_image"]

IMAGE_EXT = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm", ".pnm")
VIDEO_EXT = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".mpg", ".mpeg", ".m4v", ".wmv")
#: consecutive unreadable video frames after which a stream counts as ended
MAX_VIDEO_MISSES = 30


def natural_key(name: str) -> list[Any]:
    """Sort key that orders embedded numbers numerically: ``img2`` < ``img10``."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def read_image(path: str | os.PathLike[str]) -> tuple[np.ndarray | None, str]:
    """``(image, "")`` for a readable image file (BGR or grey uint8), else ``(None, reason)``.

    Reads the bytes and decodes them in memory: no path-encoding problems, and a FIFO or
    device is refused before anything blocks on it.
    """
    import cv2

    p = os.fspath(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        return None, f"cannot stat ({exc.strerror})"
    if not stat.S_ISREG(st.st_mode):
        return None, "not a regular file"
    try:
        with open(p, "rb") as fh:
            buf = np.frombuffer(fh.read(), np.uint8)
    except OSError as exc:
        return None, f"cannot read ({exc.strerror})"
    if buf.size == 0:
        return None, "empty file"
    truncated = _truncated(buf)
    if truncated:
        return None, truncated
    try:
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:  # e.g. a header claiming more pixels than CV_IO_MAX_IMAGE_PIXELS
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        return None, f"not decodable ({msg})"
    if img is None:
        return None, "not a decodable image (or larger than OpenCV's pixel limit)"
    if img.dtype == np.uint16:  # 16-bit PNG/TIFF: keep the top 8 bits
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        return None, f"unsupported pixel type {img.dtype}"
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    elif img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    return np.ascontiguousarray(img), ""


def _truncated(buf: np.ndarray) -> str:
    """Why a JPEG or PNG byte string is cut short ("" when complete or another format).

    OpenCV decodes a truncated JPEG with a grey bottom and only a warning on stderr: a JPEG
    must end with its EOI marker (``FF D9``, trailing padding allowed), a PNG with its IEND
    chunk.
    """
    head = buf[:8].tobytes()
    tail = buf[-64:].tobytes()
    if head[:3] == b"\xff\xd8\xff" and b"\xff\xd9" not in tail:
        return "truncated JPEG (no end-of-image marker)"
    if head == b"\x89PNG\r\n\x1a\n":
        if b"IEND" not in tail:
            return "truncated PNG (no IEND chunk)"
        return _png_chunks(buf.tobytes())
    return ""


def _png_chunks(data: bytes) -> str:
    """Why a PNG's chunk structure is broken ("" when every chunk fits in the file).

    A 130-byte PNG whose chunk claimed 271 MB made OpenCV allocate 4.2 GB and take 13 s
    (found by fuzzing): lengths are checked against the bytes actually present first.
    """
    pos, n = 8, len(data)
    while pos + 8 <= n:
        length = int.from_bytes(data[pos : pos + 4], "big")
        kind = data[pos + 4 : pos + 8]
        if length > n - pos - 12:
            return f"corrupt PNG (chunk {kind!r} at byte {pos} claims {length} bytes, {n - pos - 12} remain)"
        pos += 12 + length
        if kind == b"IEND":
            return ""
    return "corrupt PNG (no IEND chunk where the chunks end)"


@dataclass
class ImageSource:
    """An iterable of :class:`Frame`s and what is known about where they come from.

    Attributes
    ----------
    name : str
        Human-readable name (file, folder, sequence name).
    kind : str
        ``video``, ``folder``, ``glob``, ``camera``, ``mot`` or ``frames``.
    n_frames : int
        Expected number of frames (0 when unknown, e.g. a camera).
    frame_rate : float
        Frames per second (stamps are ``(index - 1) / frame_rate``).
    bad : list of (name, reason)
        Every skipped image or frame, filled while iterating.
    gt, det : MotTable or None
        A MOTChallenge folder's ground truth and public detections.
    camera : CameraModel or None
        From a ``camera.yaml`` beside the images.
    size : (width, height) or None
        Known frame size (MOTChallenge ``seqinfo.ini``, a video header), else None.
    """

    name: str
    kind: str
    n_frames: int
    frame_rate: float
    _frames: Callable[[ImageSource], Iterator[Frame]] = field(repr=False)
    bad: list[tuple[str, str]] = field(default_factory=list)
    gt: MotTable | None = None
    det: MotTable | None = None
    camera: Any = None
    size: tuple[int, int] | None = None

    def __iter__(self) -> Iterator[Frame]:
        self.bad.clear()
        return self._frames(self)

    @property
    def bad_frames(self) -> int:
        """Number of images or frames skipped so far."""
        return len(self.bad)

    def first_size(self) -> tuple[int, int]:
        """``(width, height)`` of the first readable frame (read once and remembered)."""
        if self.size is None:
            for fr in self:
                self.size = fr.size
                break
            else:
                raise InvalidInputError(f"{self.name}: no readable frame")
        return self.size

    @classmethod
    def from_frames(
        cls,
        name: str,
        frames: Callable[[], Iterable[Frame]],
        n_frames: int,
        frame_rate: float,
        **known: Any,
    ) -> ImageSource:
        """A source over frames made in memory (e.g. a simulator's), same interface."""
        return cls(name, "frames", n_frames, frame_rate, lambda _s: iter(frames()), **known)


def _file_source(name: str, kind: str, files: list[str], rate: float, **known: Any) -> ImageSource:
    def frames(src: ImageSource) -> Iterator[Frame]:
        for k, f in enumerate(files, 1):
            img, why = read_image(f)
            label = os.path.basename(f)
            if img is None:
                src.bad.append((label, why))
                continue
            if kind == "mot" and src.size is not None and src.size != (img.shape[1], img.shape[0]):
                # the sequence's boxes are in seqinfo.ini's image size (reliability probe)
                w, h = src.size
                src.bad.append(
                    (
                        label,
                        f"image size {img.shape[1]}x{img.shape[0]} differs from the sequence's {w}x{h}",
                    )
                )
                continue
            cam = src.camera
            if cam is not None and tuple(cam.size) != (img.shape[1], img.shape[0]):
                cam = None  # the camera model describes other images
            yield Frame(img, (k - 1) / rate, label, cam, k)

    return ImageSource(name, kind, len(files), rate, frames, **known)


def _images_in(folder: Path) -> list[str]:
    names = [e.name for e in os.scandir(folder) if os.path.splitext(e.name)[1].lower() in IMAGE_EXT]
    return [os.path.join(folder, n) for n in sorted(names, key=natural_key)]


def _video_source(target: str | int, name: str) -> ImageSource:
    import cv2

    cap = cv2.VideoCapture(target)
    if not cap.isOpened():
        raise InvalidInputError(f"{name}: cannot open as a video or camera")
    n = max(0, int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0))
    rate = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    rate = rate if np.isfinite(rate) and 0 < rate < 1e4 else 25.0
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    cap.release()
    is_camera = isinstance(target, int)

    def frames(src: ImageSource) -> Iterator[Frame]:
        c = cv2.VideoCapture(target)
        k = misses = 0
        try:
            while is_camera or n == 0 or k < n:
                ok, img = c.read()
                k += 1
                if not ok:
                    if not is_camera and n == 0:
                        break  # unknown length: the end of the file
                    misses += 1
                    src.bad.append((f"frame_{k:06d}", "undecodable video frame"))
                    if misses >= MAX_VIDEO_MISSES and is_camera:
                        break  # the camera stopped delivering
                    continue
                misses = 0
                yield Frame(img, (k - 1) / rate, f"frame_{k:06d}", src.camera, k)
        finally:
            c.release()

    size = (w, h) if w > 0 and h > 0 else None
    return ImageSource(name, "camera" if is_camera else "video", n, rate, frames, size=size)


def _mot_source(p: Path) -> ImageSource:
    from robopercept.io.motchallenge import read_mot, read_seqinfo

    info = read_seqinfo(p / "seqinfo.ini")
    img = (p / info.img_dir).resolve() if info is not None else None
    if img is not None and (not img.is_dir() or p.resolve() not in img.parents):
        raise DatasetFormatError(
            f"imDir {info.img_dir!r} is not a folder of the sequence", p / "seqinfo.ini"
        )
    img_dir = next(
        (d for d in (p / (info.img_dir if info else "img1"), p / "img1", p / "img") if d.is_dir()),
        p,
    )
    files = _images_in(img_dir)
    if not files:
        raise InvalidInputError(f"{p}: no images found (looked in {img_dir})")
    gt_file = p / "gt" / "gt.txt"
    det_file = next((f for f in (p / "det" / "det.txt", img_dir / "det.txt") if f.exists()), None)
    src = _file_source(
        info.name if info else p.name,
        "mot" if (info or gt_file.exists() or det_file) else "folder",
        files,
        info.frame_rate if info else 25.0,
        gt=read_mot(gt_file) if gt_file.exists() else None,
        det=read_mot(det_file) if det_file else None,
        size=(info.width, info.height) if info and info.width > 0 and info.height > 0 else None,
    )
    if (p / "camera.yaml").exists():
        from robopercept.camera import load_camera

        src.camera = load_camera(p / "camera.yaml")
    return src


def _bag_source(p: Path, topic: str | None) -> ImageSource:
    from robopercept.io.rosbag import bag_image_source, bag_topics

    if topic is None:
        images = [
            t
            for t, (m, _) in sorted(bag_topics(p).items())
            if m.endswith(("/Image", "/CompressedImage"))
        ]
        if len(images) != 1:
            raise InvalidInputError(
                f"{p}: a ROS bag needs --topic (image topics in it: {', '.join(images) or 'none'})"
            )
        topic = images[0]
    return bag_image_source(p, topic)


def open_source(
    source: str | os.PathLike[str] | int | ImageSource, topic: str | None = None
) -> ImageSource:
    """Open ``source`` as an :class:`ImageSource` (see the module docstring for the kinds).

    A ROS bag (``.bag``, ``.mcap``, ``.db3`` or a ROS 2 bag folder; ``[ros]`` extra) gives the
    images of ``topic`` (needed when the bag has more than one image topic); a ``topic`` for
    any other source is refused.

    Raises :class:`~robopercept.errors.InvalidInputError` naming the source when it does not
    exist, is of an unknown kind or holds no images.
    """
    if isinstance(source, ImageSource):
        return source
    if isinstance(source, (int, np.integer)) and not isinstance(source, bool):
        if topic is not None:
            raise InvalidInputError(f"topic {topic!r}: camera {int(source)} is not a ROS bag")
        return _video_source(int(source), f"camera {int(source)}")
    if not isinstance(source, (str, os.PathLike)):
        raise InvalidInputError(
            f"source: expected a path, glob, camera index or ImageSource, got {type(source).__name__}"
        )
    s = os.fspath(source)
    from robopercept.io.rosbag import is_bag

    if topic is not None and not is_bag(s):
        raise InvalidInputError(f"topic {topic!r}: {s} is not a ROS bag (.bag, .mcap, .db3)")
    if s.isdigit() and not os.path.exists(s):
        return _video_source(int(s), f"camera {s}")
    p = Path(s)
    if is_bag(p):
        return _bag_source(p, topic)
    if p.is_dir():
        return _mot_source(p)
    if p.exists():
        if not p.is_file():
            raise InvalidInputError(f"{p}: not a regular file or folder")
        if p.suffix.lower() in IMAGE_EXT:
            return _file_source(p.name, "folder", [s], 25.0)
        return _video_source(s, p.name)
    if any(ch in s for ch in "*?["):
        files = sorted(
            (f for f in _glob.glob(s) if os.path.splitext(f)[1].lower() in IMAGE_EXT),
            key=lambda f: natural_key(os.path.basename(f)),
        )
        if not files:
            raise InvalidInputError(f"{s}: the pattern matches no image files")
        return _file_source(s, "glob", files, 25.0)
    raise InvalidInputError(f"{s}: no such file or folder")
