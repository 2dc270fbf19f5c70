"""Range-from-image data in ROS bags: panoramas with the laser's ranges at their columns.

A range bag has

* panoramas: ``sensor_msgs/Image`` or ``CompressedImage`` already unwarped (or, with
  ``omni=True``, raw donut images unwarped here), 360 degrees wide,
  column ``c`` of a ``W``-column image looking along bearing ``pi - (c + 0.5) 2 pi / W`` in the
  robot frame (:class:`~robopercept.camera.omni.OmniUnwarper`'s and the simulator's layout; the
  first column looks backwards over the left side, bearings decrease to the right);
* the laser: ``sensor_msgs/LaserScan`` in the robot frame (beam ``k`` along
  ``angle_min + k angle_increment``);
* odometry: ``nav_msgs/Odometry``, the poses the reflection maps are drawn on.

Each panorama takes the scan nearest in stamp (within ``max_dt``; farther ones are skipped and
counted) and, per column, the beam nearest in bearing: the column's true range. Columns further
than half a beam spacing from every beam (outside a laser's field of view) and beams without a
return are NaN: unknown, left out of training and evaluation.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robopercept.camera.omni import OmniUnwarper, estimate_ring
from robopercept.core.errors import InvalidInputError
from robopercept.geometry import wrap_angle
from robopercept.io.rosbag import bag_odometry, bag_scans

__all__ = ["BagRangeData", "column_bearings", "range_data_from_bag"]


def column_bearings(width: int) -> np.ndarray:
    """Bearings ``(W,)`` rad of a 360-degree panorama's columns (``pi - (c + 0.5) 2 pi / W``)."""
    return np.pi - (np.arange(int(width)) + 0.5) * (2 * np.pi / int(width))


@dataclass
class BagRangeData:
    """Panoramas with per-column true ranges read from a bag.

    ``stamps (N,)`` s, ``panoramas`` N BGR images of one size, ``ranges (N, W)`` m (NaN:
    unknown), ``bearing (W,)`` rad, ``poses (N, 3)`` odometry ``x, y, yaw`` at the stamps;
    ``skipped`` names frames left out and why.
    """

    stamps: np.ndarray
    panoramas: list[np.ndarray]
    ranges: np.ndarray
    bearing: np.ndarray
    poses: np.ndarray
    skipped: list[tuple[str, str]] = field(default_factory=list)


def _beam_of_column(bearing: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Index of the nearest beam per column, -1 where none is within half a beam spacing."""
    d = np.abs(wrap_angle(bearing[:, None] - angles[None, :]))
    k = np.argmin(d, axis=1)
    spacing = float(np.median(np.abs(np.diff(angles)))) if len(angles) > 1 else 2 * np.pi
    return np.where(d[np.arange(len(k)), k] <= 0.5 * spacing + 1e-9, k, -1)


def range_data_from_bag(
    path: str | os.PathLike[str],
    *,
    image_topic: str | None = None,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    max_dt: float = 0.05,
    omni: bool = False,
    panorama_size: tuple[int, int] = (360, 160),
) -> BagRangeData:
    """Panoramas of ``image_topic`` with the ranges of ``scan_topic`` at their columns.

    Parameters
    ----------
    path : path
        A ROS 1 or ROS 2 bag (``[ros]`` extra).
    image_topic : str, optional
        The panoramas (None: the bag's only image topic).
    scan_topic, odom_topic : str
        ``LaserScan`` and ``Odometry`` topics.
    max_dt : float
        s; a panorama without a scan this close in stamp is skipped.
    omni : bool
        The topic holds raw omnidirectional (donut) images, forward up: each is unwarped to a
        ``panorama_size`` (width, height) panorama around the ring found in the first frame
        (:func:`~robopercept.camera.omni.estimate_ring`).

    Returns
    -------
    BagRangeData

    Raises
    ------
    InvalidInputError
        A topic is missing (the bag's topics are listed), panoramas differ in size, or no
        panorama has a scan within ``max_dt`` or lies inside the odometry's time span.
    """
    import cv2

    from robopercept.io.video import open_source

    p = Path(path)
    src = open_source(p, topic=image_topic)
    scans = bag_scans(p, scan_topic)
    odo = bag_odometry(p, odom_topic)
    order = np.argsort(scans.stamp, kind="stable")
    st_scan = scans.stamp[order]
    stamps, images, rows, skipped = [], [], [], []
    cols = None
    unwarper = None
    for fr in src:
        img = fr.image if fr.image.ndim == 3 else cv2.cvtColor(fr.image, cv2.COLOR_GRAY2BGR)
        if omni:
            if unwarper is None:
                centre, inner, outer = estimate_ring(img)
                unwarper = OmniUnwarper(centre, inner, outer, *panorama_size)
                shape_in = img.shape[:2]
            elif img.shape[:2] != shape_in:
                raise InvalidInputError(
                    f"{p}: image {fr.frame_id} is {img.shape[1]}x{img.shape[0]} px, the first "
                    f"{shape_in[1]}x{shape_in[0]}"
                )
            img = unwarper.unwarp(img)
        if cols is None:
            size = img.shape[:2]
            bearing = column_bearings(img.shape[1])
            cols = _beam_of_column(bearing, np.asarray(scans.angles, dtype=np.float64))
        elif img.shape[:2] != size:
            raise InvalidInputError(
                f"{p}: panorama {fr.frame_id} is {img.shape[1]}x{img.shape[0]} px, the first "
                f"{size[1]}x{size[0]}"
            )
        i = int(np.searchsorted(st_scan, fr.stamp))
        j = min(
            (c for c in (i - 1, i) if 0 <= c < len(st_scan)),
            key=lambda c: abs(st_scan[c] - fr.stamp),
        )
        if abs(st_scan[j] - fr.stamp) > max_dt:
            skipped.append((str(fr.frame_id), f"no scan within {max_dt:g} s"))
            continue
        if not odo.stamp[0] <= fr.stamp <= odo.stamp[-1]:
            skipped.append((str(fr.frame_id), "outside the odometry's time span"))
            continue
        r = scans.ranges[order[j]]
        rows.append(np.where(cols >= 0, r[np.maximum(cols, 0)], np.nan))
        stamps.append(fr.stamp)
        images.append(img)
    skipped += [(n, f"undecodable ({why})") for n, why in src.bad]
    if not images:
        why = "; ".join(f"{n}: {r}" for n, r in skipped[:5]) or "no frames"
        raise InvalidInputError(f"{p}: no panorama with a scan and odometry ({why})")
    if cols is not None and not (cols >= 0).any():
        raise InvalidInputError(
            f"{p}: no panorama column lies within the scan's beams (angles "
            f"{scans.angles[0]:.3f}..{scans.angles[-1]:.3f} rad)"
        )
    t = np.asarray(stamps, dtype=np.float64)
    return BagRangeData(t, images, np.asarray(rows), bearing, odo.interpolate(t).poses, skipped)
