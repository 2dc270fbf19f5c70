"""``make_detector``: detectors by name, for the CLI and the pipelines (one factory)."""

from __future__ import annotations

from robopercept.core.errors import InvalidInputError
from robopercept.detect.base import DetectorBase

__all__ = ["DETECTOR_NAMES", "make_detector"]

#: names accepted by :func:`make_detector` (plus ``onnx:MODEL.onnx``)
DETECTOR_NAMES = (
    "blobs",
    "colour-blocks",
    "windows",
    "blazepose",
    "blazepose-squares",
    "jenga-blocks",
    "jenga-blocks-fp32",
    "hog",
    "haar",
    "haar-fullbody",
    "haar-upperbody",
    "face",
)


def make_detector(name: str, *, what: str = "detector") -> DetectorBase:
    """Build the detector called ``name``.

    Parameters
    ----------
    name : str
        ``blobs`` (colour blobs), ``colour-blocks`` (colour blobs with masks: painted blocks
        as instances, 6 hue bins), ``windows``, ``blazepose`` / ``blazepose-squares`` (the
        bundled BlazePose person detector, ``[dnn]`` extra), ``jenga-blocks`` (the bundled
        Jenga block instance segmenter, int8, ``[dnn]``; ``jenga-blocks-fp32`` its float
        original), ``hog`` (HOG people), ``haar`` /
        ``haar-fullbody`` / ``haar-upperbody`` / ``face`` (Haar cascades) or
        ``onnx:MODEL.onnx`` (an ONNX SSD/YOLO model, every class).
    what : str
        The option's name in the error message.
    """
    if name == "blobs":
        from robopercept.detect.colorblobs import ColorBlobDetector

        return ColorBlobDetector()
    if name == "colour-blocks":
        from robopercept.detect.colorblobs import ColorBlobDetector

        return ColorBlobDetector(
            hue_bins=12, min_saturation=70, min_area=200, open_px=2, masks=True
        )
    if name == "windows":
        from robopercept.detect.window import WindowDetector

        return WindowDetector()
    if name in ("blazepose", "blazepose-squares"):
        from robopercept.detect.blazepose import BlazePersonDetector

        return BlazePersonDetector(crops="squares" if name.endswith("squares") else "none")
    if name in ("jenga-blocks", "jenga-blocks-fp32"):
        from robopercept.detect.segmenter import InstanceSegmenter
        from robopercept.models import bundled_path

        return InstanceSegmenter(str(bundled_path(name)), class_name="block")
    if name == "hog":
        from robopercept.detect.person import HogPersonDetector

        return HogPersonDetector()
    if name in ("haar", "haar-fullbody", "haar-upperbody", "face"):
        from robopercept.detect.person import HaarDetector

        kind = {"haar": "fullbody", "face": "face"}.get(name, name.removeprefix("haar-"))
        return HaarDetector(kind)
    if name.startswith("onnx:") and len(name) > 5:
        from robopercept.detect.dnn import OnnxDetector

        return OnnxDetector(name[5:], ignore=())
    raise InvalidInputError(
        f"{what}: expected one of {', '.join(DETECTOR_NAMES)} or onnx:MODEL.onnx, got {name!r}"
    )
