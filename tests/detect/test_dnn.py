import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError, ModelFileError
from robopercept.detect.dnn import OnnxDetector

onnx = pytest.importorskip(
    "onnx", reason="the onnx package builds the test models (make test installs it)"
)
from onnx import TensorProto, helper, numpy_helper  # noqa: E402


def _model(path, output: np.ndarray, size=(64, 64)):
    """A tiny ONNX model whose output is ``output`` (it reads its input so runtimes keep it)."""
    const = numpy_helper.from_array(output.astype(np.float32), "const")
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["const", "z"], ["out"]),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, size[1], size[0]])],
        [helper.make_tensor_value_info("out", TensorProto.FLOAT, list(output.shape))],
        [const, numpy_helper.from_array(np.zeros((), np.float32), "zero")],
    )
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    m.ir_version = 8
    onnx.save(m, str(path))
    return str(path)


IMG = np.full((120, 160, 3), 90, np.uint8)


@pytest.mark.parametrize("backend", ["onnxruntime", "cv2"])
def test_ssd_decoding_and_ignore(tmp_path, backend):
    if backend == "onnxruntime":
        pytest.importorskip("onnxruntime")
    rows = np.array(
        [
            [0, 15, 0.9, 0.1, 0.2, 0.4, 0.9],
            [0, 7, 0.8, 0.5, 0.5, 0.7, 0.8],
            [0, 15, 0.1, 0, 0, 1, 1],
        ]
    )
    det = OnnxDetector(
        _model(tmp_path / "ssd.onnx", rows[None, None], (300, 300)),
        layout="ssd",
        ignore=("car",),
        confidence=0.2,
        backend=backend,
    )
    d = det.detect(IMG)
    assert d.data["class_name"].tolist() == ["person"]
    np.testing.assert_allclose(d.xyxy[0], [16, 24, 64, 108], atol=1e-4)
    assert d.score[0] == pytest.approx(0.9)


def test_yolo_layouts_auto(tmp_path):
    # one box of class 0 at the centre of a 64x64 letterboxed input; the 160x120 image is scaled by 0.4
    v8 = np.zeros((1, 4 + 80, 3), np.float32)
    v8[0, :4, 0] = [32, 32, 16, 8]
    v8[0, 4, 0] = 0.9
    v8[0, 4 + 2, 1] = 0.1  # below confidence
    d = OnnxDetector(_model(tmp_path / "v8.onnx", v8), confidence=0.25).detect(IMG)
    assert d.data["class_name"].tolist() == ["person"]
    # letterbox: gain 0.4, pad y (64 - 48) / 2 = 8 -> box centre (80, 60), size 40 x 20
    np.testing.assert_allclose(d.xyxy[0], [60, 50, 100, 70], atol=1e-3)
    v5 = np.zeros((1, 2, 5 + 80), np.float32)
    v5[0, 0, :5] = [32, 32, 16, 8, 0.8]
    v5[0, 0, 5 + 2] = 0.9  # class 2 (car), score 0.72
    v5[0, 1, :5] = [33, 32, 16, 8, 0.5]
    v5[0, 1, 5 + 2] = 0.9  # overlapping duplicate: removed by NMS
    d5 = OnnxDetector(_model(tmp_path / "v5.onnx", v5), confidence=0.25).detect(IMG)
    assert d5.data["class_name"].tolist() == ["car"] and d5.score[0] == pytest.approx(
        0.72, abs=1e-6
    )


def test_model_errors(tmp_path):
    with pytest.raises(ModelFileError, match="not found"):
        OnnxDetector(str(tmp_path / "none.onnx")).detect(IMG)
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelFileError, match="cannot load"):
        OnnxDetector(str(bad)).detect(IMG)
    weird = _model(tmp_path / "weird.onnx", np.zeros((2, 3), np.float32))
    with pytest.raises(ModelFileError, match=r"unexpected model output shape \(2, 3\)"):
        OnnxDetector(weird).detect(IMG)
    proto = tmp_path / "m.prototxt"
    proto.write_text("name: 'x'")
    with pytest.raises(ModelFileError, match=r"Caffe|caffemodel"):
        OnnxDetector(str(proto)).detect(IMG)
    with pytest.raises(InvalidInputError, match="BGR"):
        OnnxDetector(weird).detect(np.zeros((50, 50), np.uint8))
