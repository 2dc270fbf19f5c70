"""Object labels in KITTI, YOLO, COCO and Pascal VOC.

Read and written through one model
(:class:`LabelDataset` of :class:`LabelFrame`, boxes as :class:`~robopercept.types.Detections`),
converted with class maps and filters, drawn for checking; and :func:`load_labels`, the
by-image-name lookup the drone pipeline scores against (CMP XML, COCO, YOLO).
"""

from robopercept.io.labels.coco import read_coco, write_coco
from robopercept.io.labels.convert import draw_frame, parse_class_map, read_labels, write_labels
from robopercept.io.labels.kitti import (
    KITTI_CLASSES,
    KittiTracklet,
    read_kitti,
    read_kitti_calib,
    read_kitti_tracklets,
    write_kitti,
)
from robopercept.io.labels.lookup import LabelSet, load_labels
from robopercept.io.labels.model import (
    FORMATS,
    LabelDataset,
    LabelFrame,
    assign_splits,
    image_size,
)
from robopercept.io.labels.voc import read_voc, write_voc
from robopercept.io.labels.yolo import read_yolo, read_yolo_names, write_yolo

__all__ = [
    "FORMATS",
    "KITTI_CLASSES",
    "KittiTracklet",
    "LabelDataset",
    "LabelFrame",
    "LabelSet",
    "assign_splits",
    "draw_frame",
    "image_size",
    "load_labels",
    "parse_class_map",
    "read_coco",
    "read_kitti",
    "read_kitti_calib",
    "read_kitti_tracklets",
    "read_labels",
    "read_voc",
    "read_yolo",
    "read_yolo_names",
    "write_coco",
    "write_kitti",
    "write_labels",
    "write_voc",
    "write_yolo",
]
