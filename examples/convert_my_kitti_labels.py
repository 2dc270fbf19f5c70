"""Convert KITTI labels to YOLO (or COCO / VOC), merging classes, and check one image.

    python examples/convert_my_kitti_labels.py path/to/kitti/training --to yolo --out yolo_labels

KITTI DontCare regions are kept as ignore regions where the target format has them (COCO crowd,
VOC difficult); truncated or occluded objects can be dropped into them.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import cv2

from robopercept.io.labels import draw_frame, read_labels, write_labels
from robopercept.io.video import read_image


def main() -> None:
    default = Path(os.environ.get("ROBOPERCEPT_DATA", "../shared/data")) / "kitti_labels"
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kitti", nargs="?", default=str(default), help="KITTI training folder")
    ap.add_argument("--to", default="yolo", choices=["yolo", "coco", "voc", "kitti"])
    ap.add_argument("--max-truncation", type=float, default=0.5)
    ap.add_argument("--out", default="converted_labels")
    args = ap.parse_args()
    ds = read_labels(args.kitti, "kitti")
    print("read", len(ds), "frames:", {k: v for k, v in ds.counts().items() if v})
    vehicles = {"Car": "vehicle", "Van": "vehicle", "Truck": "vehicle", "Tram": "vehicle"}
    ds = ds.remap({**vehicles, "Pedestrian": "person", "Person_sitting": "person", "Misc": None})
    ds, dropped = ds.filter(max_truncation=args.max_truncation)
    files = write_labels(ds, args.out, args.to)
    print(
        f"wrote {len(files)} files as {args.to} ({dropped} truncated objects now ignore regions):",
        {k: v for k, v in ds.counts().items() if v},
    )
    for f in ds.frames:  # draw the first frame whose image exists: the check a converter needs
        img_path = Path(args.kitti) / "training" / "image_2" / f.image
        img = read_image(img_path)[0] if img_path.is_file() else None
        if img is not None:
            out = Path(args.out) / f"check_{f.stem}.png"
            cv2.imwrite(str(out), draw_frame(img, f, ds.classes))
            print(f"drew {out}")
            break


if __name__ == "__main__":
    main()
