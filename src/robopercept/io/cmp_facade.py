"""CMP Facade Database annotations (``cmp_bNNNN.xml``): axis-aligned object rectangles.

Traps handled: the file has no root element and uses bare ``\\r`` line ends; ``<x>`` values are
the *vertical* coordinate as a fraction of the image height and ``<y>`` the horizontal one as a
fraction of the width.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError

__all__ = ["read_cmp_boxes"]


def read_cmp_boxes(
    path: str | os.PathLike[str], image_size: tuple[int, int], label: str = "window"
) -> np.ndarray:
    """Boxes ``(N, 4)`` xyxy px of objects named ``label`` in an image of ``(width, height)``."""
    p = Path(path)
    try:
        text = (
            p.read_text(encoding="utf-8", errors="replace")
            .replace("\r\n", "\n")
            .replace("\r", "\n")
        )
        text = "\n".join(
            line for line in text.splitlines() if not line.lstrip().startswith("<?xml")
        )
        root = ET.fromstring(f"<root>{text}</root>")
    except (OSError, ET.ParseError) as exc:
        raise DatasetFormatError(f"cannot parse ({exc})", p) from None
    w, h = image_size
    out = []
    for obj in root.iter("object"):
        name = (obj.findtext("labelname") or "").strip()
        if name != label:
            continue
        xs = [float(v.text.strip()) for v in obj.iter("x") if v.text]
        ys = [float(v.text.strip()) for v in obj.iter("y") if v.text]
        if len(xs) != 2 or len(ys) != 2:
            raise DatasetFormatError(f"object {name!r} without two <x> and two <y> values", p)
        rows = sorted(xs)
        cols = sorted(ys)
        out.append([cols[0] * w, rows[0] * h, cols[1] * w, rows[1] * h])
    return np.array(out, dtype=np.float64).reshape(-1, 4)
