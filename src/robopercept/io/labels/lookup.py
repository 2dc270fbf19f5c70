"""Box labels of a folder of photos in three common formats, looked up by image file name.

* **CMP XML** (CMP Facade Database): a folder of ``<stem>.xml`` (fractions of the image size;
  see :mod:`robopercept.io.cmp_facade`);
* **COCO JSON**: one ``instances*.json`` (``images[].file_name``, ``annotations[].bbox`` as
  x, y, w, h in px, ``categories[].name``; ``iscrowd`` boxes are kept apart as ignore regions);
* **YOLO txt**: a folder of ``<stem>.txt`` with ``class cx cy w h`` normalised rows; class
  names from a ``classes.txt`` (one per line) or ``data.yaml`` (``names``) in the folder or up
  to three folders above it, else the COCO-80 convention that class 0 is ``person``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError

__all__ = ["LabelSet", "load_labels"]


@dataclass
class LabelSet:
    """Labels by image stem. ``boxes_for(name, size)`` returns ``{class: (N, 4) xyxy px}``.

    Attributes
    ----------
    format : str
        ``cmp``, ``coco`` or ``yolo``.
    path : Path
        The label file or folder.
    """

    format: str
    path: Path
    _px: dict[str, dict[str, list[list[float]]]] = field(default_factory=dict)
    _ignore: dict[str, dict[str, list[list[float]]]] = field(default_factory=dict)
    _files: dict[str, Path] = field(default_factory=dict)
    _names: dict[int, str] = field(default_factory=dict)

    def has(self, name: str) -> bool:
        """True when the image (file name or stem) has labels."""
        s = Path(name).stem
        return s in self._px or s in self._files

    def __len__(self) -> int:
        return len(self._px) + len(self._files)

    def boxes_for(
        self, name: str, size: tuple[int, int]
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """(boxes, ignore regions) of one image of ``size = (width, height)`` px, by class."""
        s = Path(name).stem
        if self.format == "coco":
            return _arrays(self._px.get(s, {})), _arrays(self._ignore.get(s, {}))
        p = self._files.get(s)
        if p is None:
            return {}, {}
        if self.format == "cmp":
            from robopercept.io.cmp_facade import read_cmp_boxes

            return {c: read_cmp_boxes(p, size, c) for c in ("window", "door")}, {}
        return _read_yolo(p, size, self._names), {}


def _arrays(d: dict[str, list[list[float]]]) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=np.float64).reshape(-1, 4) for k, v in d.items()}


def _read_yolo(p: Path, size: tuple[int, int], names: dict[int, str]) -> dict[str, np.ndarray]:
    from robopercept.io.labels.yolo import yolo_rows

    w, h = size
    out: dict[str, list[list[float]]] = {}
    for cls, v in yolo_rows(p):
        pts = v.reshape(-1, 2) if len(v) > 4 else None
        if pts is None:
            cx, cy, bw, bh = v
            box = [(cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w, (cy + bh / 2) * h]
        else:  # a segmentation polygon: its bounding box
            box = [*(pts.min(0) * (w, h)), *(pts.max(0) * (w, h))]
        name = names.get(cls, "person" if cls == 0 and not names else str(cls))
        out.setdefault(name, []).append(box)
    return _arrays(out)


def _yolo_names(folder: Path) -> dict[int, str]:
    from robopercept.io.labels.yolo import read_yolo_names

    names = read_yolo_names(folder)
    return dict(enumerate(names)) if names else {}


def _load_coco(p: Path) -> LabelSet:
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        for key in ("images", "annotations", "categories"):
            if not isinstance(data[key], list):  # fuzzing: "annotations": 7777... crashed here
                raise TypeError(f"{key!r} must be a list, got {type(data[key]).__name__}")
        images = {int(im["id"]): Path(str(im["file_name"])).stem for im in data["images"]}
        cats = {int(c["id"]): str(c["name"]) for c in data["categories"]}
        anns = data["annotations"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DatasetFormatError(
            f"not a COCO annotation file ({type(exc).__name__}: {exc})", p
        ) from None
    ls = LabelSet("coco", p)
    for stem in images.values():
        ls._px.setdefault(stem, {})
    for k, a in enumerate(anns):
        try:
            stem, cat = images[int(a["image_id"])], cats[int(a["category_id"])]
            x, y, w, h = (float(v) for v in a["bbox"])
        except (KeyError, ValueError, TypeError):
            raise DatasetFormatError(
                f"annotation {k}: bad image_id, category_id or bbox", p
            ) from None
        if not (np.isfinite([x, y, w, h]).all() and w >= 0 and h >= 0):
            raise DatasetFormatError(f"annotation {k}: bbox {a['bbox']} is not a box", p)
        target = ls._ignore if a.get("iscrowd") else ls._px
        target.setdefault(stem, {}).setdefault(cat, []).append([x, y, x + w, y + h])
    return ls


def load_labels(path: str | os.PathLike[str]) -> LabelSet:
    """Labels from a COCO ``.json`` file, or a folder of CMP ``.xml`` or YOLO ``.txt`` files.

    Raises
    ------
    InvalidInputError
        When the path does not exist or holds no label file of a known format.
    DatasetFormatError
        For a malformed file (named, with the line where it applies).
    """
    p = Path(path)
    if not p.exists():
        raise InvalidInputError(f"--labels {p}: does not exist")
    if p.is_file():
        if p.suffix.lower() != ".json":
            raise InvalidInputError(
                f"--labels {p}: expected a COCO .json file or a folder of CMP .xml / YOLO .txt files"
            )
        return _load_coco(p)
    xml = {f.stem: f for f in p.glob("*.xml")}
    txt = {f.stem: f for f in p.glob("*.txt") if f.name not in ("classes.txt", "README.txt")}
    if xml and len(xml) >= len(txt):
        return LabelSet("cmp", p, _files=xml)
    if txt:
        return LabelSet("yolo", p, _files=txt, _names=_yolo_names(p))
    raise InvalidInputError(f"--labels {p}: no .xml (CMP) or .txt (YOLO) label files in it")
