"""Bundled model files and model descriptions.

Bundled model files with their recipes, licences and measured accuracy (see ``README.md``
here), and :func:`model_info` for any ONNX file (``robopercept models``).
"""

from __future__ import annotations

import json
import os
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["BUNDLED", "bundled_path", "model_info"]

#: name -> description of every model file shipped in this package
BUNDLED: dict[str, dict[str, str]] = {
    "blazepose": {
        "file": "blazepose_detector.onnx",
        "task": "person detection (face box + 4 body keypoints, full-body box decoded)",
        "use": "detector 'blazepose' / 'blazepose-squares'; drone --person auto",
        "licence": "Apache-2.0 (MediaPipe authors; NOTICE)",
        "recipe": "robopercept/models/recipes/convert_blazepose.py (mediapipe 0.10.21 wheel)",
        "accuracy": "AP@0.5 0.134 all / 0.369 people >= 30 % of image height on 40 held-out "
        "COCO photos (HOG 0.002 / 0.005)",
    },
    "jenga-blocks": {
        "file": "jenga_blocks_int8.onnx",
        "task": "instance segmentation of Jenga blocks (LiteUNet-16 int8, foreground + boundary)",
        "use": "detector 'jenga-blocks' (InstanceSegmenter); 28 ms at 640x480 on 2 threads",
        "licence": "MIT (trained here on our renders; recipe in jenga_blocks.json)",
        "recipe": "jenga-blocks-fp32 quantised: robopercept/models/recipes/"
        "quantize_jenga_blocks.py (24 calibration renders, seed 400)",
        "accuracy": "mask AP 0.452 / AP50 0.710 on 20 unseen rendered towers (seed 300); "
        "0.559 / 0.817 on 50 (seed 301)",
    },
    "jenga-blocks-fp32": {
        "file": "jenga_blocks.onnx",
        "task": "instance segmentation of Jenga blocks (LiteUNet-16, foreground + boundary)",
        "use": "detector 'jenga-blocks-fp32' (InstanceSegmenter); 45 ms at 640x480, 2 threads",
        "licence": "MIT (trained here on our renders; recipe in jenga_blocks.json)",
        "recipe": "robopercept dataset jenga (400 + 50 images) + robopercept train (35 min CPU)",
        "accuracy": "mask AP 0.449 / AP50 0.710 on 20 unseen rendered towers (seed 300); "
        "0.557 / 0.806 on 50 (seed 301)",
    },
}


def bundled_path(name: str) -> Path:
    """Path of the bundled model ``name`` (a key of :data:`BUNDLED`)."""
    return Path(str(resources.files("robopercept.models") / BUNDLED[name]["file"]))


def model_info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What an ONNX file is: size, inputs, outputs, model card.

    Size, inputs and outputs of an ONNX file, plus its ``model_card.json`` (written by
    ``robopercept train``) when one lies beside it.
    """
    p = Path(path)
    info: dict[str, Any] = {"path": str(p), "size_mib": round(p.stat().st_size / 2**20, 2)}
    try:
        import onnxruntime as ort

        sess = ort.InferenceSession(str(p), providers=["CPUExecutionProvider"])
        info["inputs"] = {i.name: list(i.shape) for i in sess.get_inputs()}
        info["outputs"] = {o.name: list(o.shape) for o in sess.get_outputs()}
    except ImportError:
        info["inputs"] = "? (install robopercept[dnn] to read the graph)"
    except Exception as exc:  # onnxruntime raises its own untyped errors
        info["error"] = f"not a loadable ONNX model ({exc})"
    card = p.parent / "model_card.json"
    if card.is_file():
        try:
            c = json.loads(card.read_text())
            info["card"] = {k: c[k] for k in ("architecture", "measured", "recipe") if k in c}
        except (OSError, ValueError):
            info["card"] = "unreadable model_card.json"
    return info
