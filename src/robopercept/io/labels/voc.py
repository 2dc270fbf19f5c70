"""Pascal VOC XML labels.

One ``<stem>.xml`` per image (``filename``, ``size``, ``object`` with
``name``, ``truncated``, ``difficult`` and ``bndbox`` ``xmin ymin xmax ymax``).

VOC's box corners are 1-based pixel indices, inclusive: the continuous box is ``[xmin - 1,
xmax] x [ymin - 1, ymax]``. Read and written with that rule, so integer boxes survive a
round trip exactly. ``difficult`` objects are ignore regions (VOC's own evaluation rule).

Instance masks live beside ``Annotations/`` in ``SegmentationObject/<stem>.png``: a palette PNG
whose index k (1, 2, ...) is the k-th ``<object>`` of the XML, 0 the background and 255 VOC's
"void" (object borders and unlabelled regions, in no mask). Read when the folder is there (the
palette indices, not the colours); written for frames whose boxes carry masks, with VOC's
colour map.
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from robopercept.core.atomic import atomic_write_bytes, atomic_write_text
from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.io.labels.model import LabelDataset, LabelFrame, check_box
from robopercept.types import Detections

__all__ = ["read_voc", "write_voc"]


def _text(node, tag: str, where: Path) -> str:
    e = node.find(tag)
    if e is None or e.text is None:
        raise DatasetFormatError(f"missing <{tag}>", where)
    return e.text.strip()


def read_voc(path: str | os.PathLike[str]) -> LabelDataset:
    """Read a folder of VOC ``.xml`` files (or its ``Annotations/`` subfolder)."""
    import defusedxml.ElementTree as ET

    p = Path(path)
    if (p / "Annotations").is_dir():
        p = p / "Annotations"
    seg_dir = p.parent / "SegmentationObject"
    files = sorted(p.glob("*.xml"))
    if not files:
        raise InvalidInputError(f"{p}: no VOC .xml files in it")
    classes: list[str] = []
    frames = []
    for f in files:
        try:
            root = ET.fromstring(f.read_bytes())
        except Exception as exc:  # defusedxml/expat errors have no common base but Exception
            raise DatasetFormatError(f"not valid XML ({' '.join(str(exc).split())})", f) from None
        if root.tag != "annotation":
            raise DatasetFormatError(f"expected <annotation>, got <{root.tag}>", f)
        name = root.findtext("filename", default=f.stem + ".jpg").strip()
        size = None
        s = root.find("size")
        if s is not None:
            try:
                size = (int(float(_text(s, "width", f))), int(float(_text(s, "height", f))))
            except ValueError:
                raise DatasetFormatError("<size> width/height are not numbers", f) from None
        xyxy, cls, trunc, ignore, index = [], [], [], [], []
        for k, o in enumerate(root.iter("object")):
            c = _text(o, "name", f)
            bb = o.find("bndbox")
            if bb is None:
                raise DatasetFormatError(f"object {k} ({c}): no <bndbox>", f)
            try:
                x1, y1, x2, y2 = (float(_text(bb, t, f)) for t in ("xmin", "ymin", "xmax", "ymax"))
                diff = int(float(o.findtext("difficult", default="0") or 0))
                tr = float(o.findtext("truncated", default="0") or 0)
            except ValueError:
                raise DatasetFormatError(f"object {k} ({c}): a value is not a number", f) from None
            box = [x1 - 1, y1 - 1, x2, y2]
            check_box(box, f)
            if diff:
                ignore.append(box)
                continue
            if c not in classes:
                classes.append(c)
            xyxy.append(box)
            cls.append(classes.index(c))
            trunc.append(tr)
            index.append(k + 1)
        png = seg_dir / f"{f.stem}.png"
        det = Detections(
            np.array(xyxy).reshape(-1, 4),
            class_id=np.array(cls, np.int64),
            data={"truncated": np.array(trunc, dtype=np.float64)},
            mask=_read_instances(png, index, size) if png.is_file() else None,
        )
        frames.append(LabelFrame(name, size, det, np.array(ignore).reshape(-1, 4)))
    return LabelDataset(frames, classes, "voc", Path(path))


def _read_instances(png: Path, index: list[int], size: tuple[int, int] | None) -> np.ndarray:
    """Masks ``(N, H, W)`` bool of the objects numbered ``index`` in the palette PNG ``png``."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(png) as im:
            if im.mode not in ("P", "L"):
                raise DatasetFormatError(
                    f"expected a palette (or 8-bit grey) PNG of object indices, got mode {im.mode}",
                    png,
                )
            ids = np.asarray(im)
    except (OSError, UnidentifiedImageError) as exc:
        raise DatasetFormatError(f"not a readable PNG ({exc})", png) from None
    if size is not None and ids.shape != (size[1], size[0]):
        raise DatasetFormatError(
            f"{ids.shape[1]}x{ids.shape[0]} px, but the XML's <size> is {size[0]}x{size[1]}", png
        )
    return ids[None] == np.asarray(index, dtype=np.int64).reshape(-1, 1, 1)


def _voc_palette() -> list[int]:
    """VOC's colour map (index bits spread over R, G, B), 256 x RGB flattened."""
    pal = []
    for i in range(256):
        r = g = b = 0
        c = i
        for j in range(8):
            r |= ((c >> 0) & 1) << (7 - j)
            g |= ((c >> 1) & 1) << (7 - j)
            b |= ((c >> 2) & 1) << (7 - j)
            c >>= 3
        pal += [r, g, b]
    return pal


def _write_instances(path: Path, masks: np.ndarray) -> Path:
    """The object-index PNG of masks ``(N, H, W)`` (object k + 1 where mask k; later wins)."""
    import io

    from PIL import Image

    if len(masks) > 254:
        raise InvalidInputError(f"{path}: {len(masks)} objects; VOC's PNG holds at most 254")
    ids = np.zeros(masks.shape[1:], np.uint8)
    for k, m in enumerate(masks):
        ids[m] = k + 1
    im = Image.fromarray(ids, mode="P")
    im.putpalette(_voc_palette())
    buf = io.BytesIO()
    im.save(buf, format="PNG")
    return atomic_write_bytes(path, buf.getvalue())


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:.2f}"


def write_voc(ds: LabelDataset, out: str | os.PathLike[str]) -> list[Path]:
    """Write ``out/Annotations/<stem>.xml`` per frame (ignore regions as ``difficult``).

    Frames whose boxes carry masks also get ``out/SegmentationObject/<stem>.png``.
    """
    d = Path(out) / "Annotations"
    written = []
    for f in ds.frames:
        if f.boxes.mask is not None and len(f.boxes):
            written.append(
                _write_instances(Path(out) / "SegmentationObject" / f"{f.stem}.png", f.boxes.mask)
            )
        objs = []
        rows = [
            (ds.classes[int(c)], b, 0) for c, b in zip(f.boxes.class_id, f.boxes.xyxy, strict=True)
        ]
        rows += [("DontCare", b, 1) for b in f.ignore]
        tr = f.boxes.data.get("truncated")
        for i, (c, b, diff) in enumerate(rows):
            t = 1 if (tr is not None and i < len(tr) and tr[i] > 0) else 0
            x1, y1, x2, y2 = b
            objs.append(
                f"  <object>\n    <name>{escape(c)}</name>\n    <truncated>{t}</truncated>\n"
                f"    <difficult>{diff}</difficult>\n    <bndbox>\n"
                f"      <xmin>{_num(x1 + 1)}</xmin>\n      <ymin>{_num(y1 + 1)}</ymin>\n"
                f"      <xmax>{_num(x2)}</xmax>\n      <ymax>{_num(y2)}</ymax>\n    </bndbox>\n  </object>\n"
            )
        size = ""
        if f.size is not None:
            size = f"  <size>\n    <width>{f.size[0]}</width>\n    <height>{f.size[1]}</height>\n    <depth>3</depth>\n  </size>\n"
        xml = f"<annotation>\n  <filename>{escape(f.image)}</filename>\n{size}{''.join(objs)}</annotation>\n"
        written.append(atomic_write_text(d / f"{f.stem}.xml", xml))
    return written
