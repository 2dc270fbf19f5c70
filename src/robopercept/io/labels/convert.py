"""Label I/O by format name, class maps and drawing.

Read and write any of the label formats, convert between them with a class map and the
KITTI filters, and draw labels on their images (the check that a conversion is right).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.io.labels.model import FORMATS, LabelDataset

__all__ = ["parse_class_map", "read_labels", "write_labels"]


def read_labels(
    path: str | os.PathLike[str], fmt: str, images: str | os.PathLike[str] | None = None
) -> LabelDataset:
    """Read labels of format ``fmt`` (``kitti``, ``yolo``, ``coco``, ``voc``) from ``path``."""
    p = Path(path)
    if not p.exists():
        raise InvalidInputError(f"{p}: does not exist")
    if fmt == "kitti":
        from robopercept.io.labels.kitti import read_kitti

        return read_kitti(p, images)
    if fmt == "yolo":
        from robopercept.io.labels.yolo import read_yolo

        return read_yolo(p, images)
    if fmt == "coco":
        from robopercept.io.labels.coco import read_coco

        if p.is_dir():
            js = sorted(p.glob("*.json"))
            if len(js) != 1:
                raise InvalidInputError(f"{p}: expected one COCO .json file in it, found {len(js)}")
            p = js[0]
        return read_coco(p)
    if fmt == "voc":
        from robopercept.io.labels.voc import read_voc

        return read_voc(p)
    raise InvalidInputError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")


def write_labels(ds: LabelDataset, out: str | os.PathLike[str], fmt: str) -> list[Path]:
    """Write ``ds`` under the folder ``out`` in format ``fmt``; returns the files written."""
    o = Path(out)
    if fmt == "kitti":
        from robopercept.io.labels.kitti import write_kitti

        return write_kitti(ds, o)
    if fmt == "yolo":
        from robopercept.io.labels.yolo import write_yolo

        return write_yolo(ds, o, segments=any(f.boxes.polygon is not None for f in ds.frames))
    if fmt == "coco":
        from robopercept.io.labels.coco import write_coco

        return [write_coco(ds, o / "instances.json")]
    if fmt == "voc":
        from robopercept.io.labels.voc import write_voc

        return write_voc(ds, o)
    raise InvalidInputError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")


def parse_class_map(text: str | None, classes: list[str]) -> Mapping[str, str | None]:
    """Parse a class map and check it against ``classes``.

    ``"Car=vehicle,Van=vehicle,Misc=-"`` (``-`` drops a class) or a YAML file of the same
    mapping.
    """
    if not text:
        return {}
    p = Path(text)
    if p.suffix.lower() in (".yaml", ".yml") and p.is_file():
        import yaml

        from robopercept.io.csvtable import read_text

        data = yaml.safe_load(read_text(p))
        if not isinstance(data, dict):
            raise InvalidInputError(f"--classes {p}: expected a mapping 'source: target'")
        pairs = [(str(k), None if v in (None, "-") else str(v)) for k, v in data.items()]
    else:
        pairs = []
        for item in text.split(","):
            k, sep, v = item.partition("=")
            if not sep or not k.strip():
                raise InvalidInputError(f"--classes: expected SRC=DST pairs, got {item!r}")
            pairs.append((k.strip(), None if v.strip() in ("", "-") else v.strip()))
    unknown = [k for k, _ in pairs if k not in classes]
    if unknown:
        raise InvalidInputError(
            f"--classes: {', '.join(unknown)} not among the labels' classes ({', '.join(classes)})"
        )
    return dict(pairs)


def draw_frame(image: np.ndarray, frame, classes: list[str]) -> np.ndarray:
    """Draw a frame's labels on its image.

    ``image`` with the frame's boxes (a colour per class, the class name) and its ignore
    regions (grey, dashed-looking thin boxes).
    """
    import cv2

    out = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    rng = np.random.default_rng(7)
    colours = (rng.uniform(60, 255, (max(len(classes), 1), 3))).astype(int).tolist()
    for r in frame.ignore:
        x1, y1, x2, y2 = np.round(r).astype(int).tolist()
        cv2.rectangle(out, (x1, y1), (x2, y2), (160, 160, 160), 1)
    for c, b in zip(frame.boxes.class_id, frame.boxes.xyxy, strict=True):
        x1, y1, x2, y2 = np.round(b).astype(int).tolist()
        col = colours[int(c) % len(colours)]
        cv2.rectangle(out, (x1, y1), (x2, y2), col, 2)
        cv2.putText(
            out,
            classes[int(c)],
            (x1, max(12, y1 - 3)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            col,
            1,
            cv2.LINE_AA,
        )
    if frame.boxes.polygon is not None:
        for c, q in zip(frame.boxes.class_id, frame.boxes.polygon, strict=True):
            cv2.polylines(
                out, [np.round(q).astype(np.int32)], True, colours[int(c) % len(colours)], 1
            )
    return out
