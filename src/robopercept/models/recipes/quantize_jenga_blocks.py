"""Recipe: ``jenga_blocks_int8.onnx`` from ``jenga_blocks.onnx`` by static int8 quantisation.

Run once (``python -m robopercept.models.recipes.quantize_jenga_blocks OUT.onnx``; needs
onnxruntime, which carries the quantiser). Calibration: 24 rendered towers of dataset seed 400
(disjoint from the training seed 100, validation 200 and test 300/301 sets), preprocessed as
the segmenter does. QDQ format, per-channel int8 weights, uint8 activations, after ONNX
Runtime's model pre-processing (symbolic shape inference skipped: the input size is dynamic).

Measured (2-core machine, 640x480, 2 threads): 28.2 ms vs 45.3 ms for the float model in the
same run; mask AP 0.452 / 0.559 on the test sets (seed 300: 20 images, 301: 50) vs the float
model's 0.449 / 0.557 (``tests/detect/test_jenga_segmenter.py`` asserts both and their gap).
"""

from __future__ import annotations

import contextlib
import sys
import tempfile
from pathlib import Path


def main(out: str) -> None:
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    from robopercept.learn.nn.maps import preprocess
    from robopercept.models import bundled_path
    from robopercept.sim.datasets.jenga import render_jenga

    images = [preprocess(render_jenga(400, i).image)[0] for i in range(24)]

    class Calibration(CalibrationDataReader):
        def __init__(self) -> None:
            self.it = iter(images)

        def get_next(self) -> dict | None:
            x = next(self.it, None)
            return None if x is None else {"image": x}

    dest = str(Path(out).resolve())
    # onnxruntime's pre-processing leaves scratch files (sym_shape_infer_temp.onnx, external
    # data) in the working directory: run it inside the temporary one
    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(
            str(bundled_path("jenga-blocks-fp32")), str(pre), skip_symbolic_shape=True
        )
        quantize_static(
            str(pre),
            dest,
            Calibration(),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "jenga_blocks_int8.onnx")
