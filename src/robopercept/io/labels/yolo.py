"""YOLO (Ultralytics) txt labels.

``class cx cy w h`` normalised by the image size (detection)
or ``class x1 y1 x2 y2 ...`` (a segmentation polygon), one object per line; class names in
``classes.txt`` (one per line) or ``data.yaml`` (``names``). Layouts: ``images/<split>/`` with
``labels/<split>/`` beside it (Ultralytics' rule: ``/images/`` -> ``/labels/``), or one folder
of ``.txt`` files. Numbers are written as ``%g`` (6 significant digits), Ultralytics' own
precision, so a YOLO file read and written back is identical.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_text
from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.io.csvtable import read_text
from robopercept.io.labels.model import (
    LabelDataset,
    LabelFrame,
    image_size,
    read_image_sizes,
    write_image_sizes,
)
from robopercept.types import Detections

__all__ = ["SPLITS", "read_yolo", "read_yolo_names", "write_yolo"]

_IMAGE_EXT = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff")


def read_yolo_names(folder: Path) -> list[str] | None:
    """Class names from ``classes.txt`` or ``data.yaml`` in ``folder`` or up to 3 above it."""
    for d in [folder, *list(folder.parents)[:3]]:
        f = d / "classes.txt"
        if f.is_file():
            return [n.strip() for n in read_text(f).splitlines() if n.strip()]
        y = d / "data.yaml"
        if y.is_file():
            import yaml

            try:
                data = yaml.safe_load(read_text(y)) or {}
            except yaml.YAMLError as exc:
                raise DatasetFormatError(
                    f"cannot parse ({' '.join(str(exc).split())})", y
                ) from None
            names = data.get("names") if isinstance(data, dict) else None
            if isinstance(names, dict):
                try:
                    m = {int(k): str(v) for k, v in names.items()}
                except (TypeError, ValueError):
                    raise DatasetFormatError("names: expected integer keys", y) from None
                return [m.get(i, str(i)) for i in range(max(m) + 1)] if m else []
            if isinstance(names, list):
                return [str(n) for n in names]
            raise DatasetFormatError("expected a 'names' list or mapping", y)
    return None


def _layout(path: Path) -> tuple[Path, Path | None]:
    """(label folder, image folder or None)."""
    if path.name != "labels" and (path / "labels").is_dir():
        path = path / "labels"
    txt = [f for f in path.glob("*.txt") if f.name not in ("classes.txt", "README.txt")]
    if not txt:
        subs = [d for d in sorted(path.iterdir()) if d.is_dir()] if path.is_dir() else []
        if len(subs) == 1:  # labels/val2017/
            return _layout(subs[0])
        raise InvalidInputError(f"{path}: no YOLO label .txt files in it")
    parts = list(path.parts)
    if "labels" in parts:
        i = len(parts) - 1 - parts[::-1].index("labels")
        img = Path(*parts[:i], "images", *parts[i + 1 :])
        if img.is_dir():
            return path, img
    return path, None


SPLITS = ("train", "val", "test")


def _yaml(y: Path) -> dict:
    import yaml

    try:
        data = yaml.safe_load(read_text(y)) or {}
    except yaml.YAMLError as exc:
        raise DatasetFormatError(f"cannot parse ({' '.join(str(exc).split())})", y) from None
    if not isinstance(data, dict):
        raise DatasetFormatError("expected a mapping (path, train, val, names)", y)
    return data


def _split_dirs(y: Path, data: dict, split: str) -> list[Path]:
    """Image folders of one split of a ``data.yaml`` (a folder, a list, or a .txt of images)."""
    root = Path(str(data.get("path") or "."))
    root = root if root.is_absolute() else y.parent / root
    entry = data.get(split)
    if entry is None:
        return []
    out = []
    for item in entry if isinstance(entry, list) else [entry]:
        p = root / str(item)
        if p.suffix == ".txt" and p.is_file():  # a list of image files, one per line
            for line in read_text(p).splitlines():
                if line.strip():
                    f = Path(line.strip())
                    out.append((f if f.is_absolute() else root / f).parent)
        elif p.is_dir() or _labels_of(p).is_dir():  # images not (yet) placed: labels alone
            out.append(p)
        else:
            raise DatasetFormatError(f"{split}: {p} is neither a folder nor a list of images", y)
    return list(dict.fromkeys(out))


def _labels_of(images: Path) -> Path:
    """Ultralytics' rule: the label folder of ``.../images/...`` is ``.../labels/...``."""
    parts = list(images.parts)
    if "images" not in parts:
        return images
    i = len(parts) - 1 - parts[::-1].index("images")
    return Path(*parts[:i], "labels", *parts[i + 1 :])


def read_yolo(
    path: str | os.PathLike[str],
    images: str | os.PathLike[str] | None = None,
    classes: list[str] | None = None,
    split: str | None = None,
) -> LabelDataset:
    """Read YOLO labels.

    ``path`` is a label folder (or a dataset folder with ``labels/``), or a ``data.yaml``
    (Ultralytics: ``path``, ``train``/``val``/``test`` as folders, lists of folders or ``.txt``
    lists of images, ``names``): every split it names is read (or only ``split``) and each
    frame carries its split. Image sizes (needed to get pixels) come from the images
    (``images`` or the Ultralytics twin folder), else from an ``image_sizes.csv`` beside the
    labels (which :func:`write_yolo` writes); a label file with neither raises, naming it.
    """
    p = Path(path)
    flat = p.is_dir() and any(
        f.name not in ("classes.txt", "README.txt") for f in (p / "labels").glob("*.txt")
    )
    if p.is_dir() and (p / "data.yaml").is_file() and (split is not None or not flat):
        p = p / "data.yaml"  # a dataset folder whose labels are split
    if p.suffix in (".yaml", ".yml") and p.is_file():
        data = _yaml(p)
        names = classes if classes is not None else read_yolo_names(p.parent)
        if split is not None and split not in SPLITS:
            raise InvalidInputError(f"split: expected one of {', '.join(SPLITS)}, got {split!r}")
        frames, seen = [], set()
        for sp in [split] if split is not None else list(SPLITS):
            for d in _split_dirs(p, data, sp):
                key = (sp, d.resolve())
                if key in seen:
                    continue
                seen.add(key)
                part = _read_folder(_labels_of(d), d if d.is_dir() else None, names)
                for f in part.frames:
                    f.split = sp
                frames.extend(part.frames)
                names = part.classes
        if not frames:
            raise InvalidInputError(f"{p}: no split ({', '.join(SPLITS)}) with YOLO labels")
        return LabelDataset(frames, list(names or []), "yolo", p)
    return _read_folder(p, Path(images) if images is not None else None, classes)


def _read_folder(path: Path, images: Path | None, classes: list[str] | None) -> LabelDataset:
    """One folder of YOLO label files."""
    labels, img_dir = _layout(Path(path))
    img_dir = images if images is not None else img_dir
    names = classes if classes is not None else read_yolo_names(labels)
    sizes = read_image_sizes(labels)
    raw = []
    for f in sorted(f for f in labels.glob("*.txt") if f.name not in ("classes.txt", "README.txt")):
        img = None
        if img_dir is not None:
            img = next(
                (img_dir / (f.stem + e) for e in _IMAGE_EXT if (img_dir / (f.stem + e)).is_file()),
                None,
            )
        if img is None and f.stem in sizes:
            raw.append((f.stem + ".png", sizes[f.stem], yolo_rows(f)))
            continue
        if img is None:
            raise DatasetFormatError(
                f"no image for this label file in {img_dir or 'an images/ folder beside labels/'} (YOLO boxes are normalised: the image size is needed)",
                f,
            )
        raw.append((img.name, image_size(img), yolo_rows(f)))
    if not raw:
        raise InvalidInputError(f"{labels}: no YOLO label .txt files")
    top = max((c for _, _, rows in raw for c, _ in rows), default=-1)
    if names is None:
        names = [str(i) for i in range(top + 1)]
    if top >= len(names):
        raise DatasetFormatError(f"class id {top} but only {len(names)} class names", labels)
    return _frames(raw, names, Path(path))


def yolo_rows(f: Path) -> list[tuple[int, np.ndarray]]:
    """The ``(class, values)`` rows of one YOLO label file.

    Values are normalised: 4 for a box, an even number above 4 for a polygon; malformed lines
    raise naming file and line.
    """
    rows = []
    for n, line in enumerate(read_text(f).splitlines(), 1):
        p = line.split()
        if not p:
            continue
        try:
            c, v = int(p[0]), np.array([float(x) for x in p[1:]])
        except ValueError:
            raise DatasetFormatError(
                f"expected 'class cx cy w h', got {line.strip()[:60]!r}", f, n
            ) from None
        if c < 0 or len(v) < 4 or (len(v) > 4 and len(v) % 2) or not np.isfinite(v).all():
            raise DatasetFormatError(
                f"expected 'class cx cy w h' or 'class x1 y1 x2 y2 ...', got {line.strip()[:60]!r}",
                f,
                n,
            )
        if np.any(v < -1e-6) or np.any(v > 1 + 1e-6):
            raise DatasetFormatError(
                f"expected values normalised to [0, 1], got {line.strip()[:60]!r}", f, n
            )
        rows.append((c, v))
    return rows


def _frames(raw: list, names: list[str], source: Path) -> LabelDataset:
    frames = []
    for name, (w, h), rows in raw:
        xyxy, poly, cls = [], [], []
        for c, v in rows:
            if len(v) == 4:
                cx, cy, bw, bh = v
                xyxy.append(
                    [(cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w, (cy + bh / 2) * h]
                )
                poly.append(None)
            else:
                pts = v.reshape(-1, 2) * (w, h)
                xyxy.append([*pts.min(0), *pts.max(0)])
                poly.append(pts)
            cls.append(c)
        polygons = None
        if any(p is not None for p in poly):
            polygons = [
                p if p is not None else _box_polygon(b) for p, b in zip(poly, xyxy, strict=True)
            ]
        frames.append(
            LabelFrame(
                name,
                (w, h),
                Detections(
                    np.array(xyxy).reshape(-1, 4),
                    class_id=np.array(cls, np.int64),
                    polygon=polygons,
                ),
            )
        )
    return LabelDataset(frames, list(names), "yolo", source)


def _box_polygon(b: list[float] | np.ndarray) -> np.ndarray:
    x1, y1, x2, y2 = b
    return np.array([[x1, y1], [x2, y1], [x2, y2], [x1, y2]], dtype=np.float64)


def _split_order(name: str) -> tuple[int, str]:
    return (SPLITS.index(name) if name in SPLITS else len(SPLITS), name)


def _g(x: float) -> str:
    return f"{x:.6g}"


def write_yolo(ds: LabelDataset, out: str | os.PathLike[str], segments: bool = False) -> list[Path]:
    """Write ``out/labels/<stem>.txt`` per frame and ``out/classes.txt`` + ``out/data.yaml``.

    Frames with a ``split`` go to ``out/labels/<split>/`` (each split with its
    ``image_sizes.csv``) and ``data.yaml`` names ``images/<split>`` for each (put or link the
    images there); without splits ``train`` and ``val`` are both ``images``. With
    ``segments`` objects with a polygon are written as YOLO-seg polygons. Ignore regions have
    no YOLO form and are left out (count them before converting).
    """
    import yaml

    o = Path(out)
    written = []
    splits = sorted({f.split for f in ds.frames if f.split is not None}, key=_split_order)
    if splits and any(f.split is None for f in ds.frames):
        raise InvalidInputError("write_yolo: some frames have a split and some do not")
    for f in ds.frames:
        if f.size is None:
            raise InvalidInputError(
                f"{f.image}: the image size is unknown; YOLO needs it (give --images)"
            )
        w, h = f.size
        b = f.boxes
        lines = []
        for i in range(len(b)):
            c = int(b.class_id[i])
            if segments and b.polygon is not None:
                pts = np.clip(b.polygon[i] / (w, h), 0, 1).ravel()
                lines.append(f"{c} " + " ".join(_g(x) for x in pts))
                continue
            x1, y1, x2, y2 = b.xyxy[i]
            if min(x1, y1) < -1e-6 * max(w, h) or x2 > w * (1 + 1e-6) or y2 > h * (1 + 1e-6):
                # beyond the image: clipped; within YOLO's own rounding (1e-6) kept, so a YOLO
                # file reads and writes back unchanged
                x1, y1, x2, y2 = np.clip(b.xyxy[i], 0, [w, h, w, h])
            vals = ((x1 + x2) / 2 / w, (y1 + y2) / 2 / h, (x2 - x1) / w, (y2 - y1) / h)
            lines.append(f"{c} " + " ".join(_g(x) for x in vals))
        sub = o / "labels" / f.split if f.split is not None else o / "labels"
        written.append(atomic_write_text(sub / f"{f.stem}.txt", "".join(x + "\n" for x in lines)))
    written.append(atomic_write_text(o / "classes.txt", "".join(c + "\n" for c in ds.classes)))
    data: dict = {"path": "."}
    if splits:
        for sp in splits:
            part = [f for f in ds.frames if f.split == sp]
            written.append(write_image_sizes(ds, o / "labels" / sp / "image_sizes.csv", part))
            data[sp] = f"images/{sp}"
    else:
        written.append(write_image_sizes(ds, o / "image_sizes.csv"))
        data.update({"train": "images", "val": "images"})
    data["names"] = dict(enumerate(ds.classes))
    written.append(atomic_write_text(o / "data.yaml", yaml.safe_dump(data, sort_keys=False)))
    return written
