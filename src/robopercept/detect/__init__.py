"""Detectors returning :class:`robopercept.types.Detections`."""

from robopercept.detect.colorblobs import ColorBlobDetector

__all__ = ["ColorBlobDetector"]
