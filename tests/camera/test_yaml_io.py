import cv2
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from robopercept.camera import PinholeCamera, load_camera
from robopercept.core.errors import DatasetFormatError, InvalidInputError

CAM = PinholeCamera(
    [[536.07, 0, 342.37], [0, 536.02, 235.54], [0, 0, 1]],
    [-0.2651, -0.0467, 0.0018, -0.0003, 0.2523],
    (640, 480),
    name="left",
)


def test_round_trip_ros(tmp_path):
    p = tmp_path / "cam.yaml"
    CAM.save(p)
    d = yaml.safe_load(p.read_text())
    assert d["distortion_model"] == "plumb_bob" and d["image_width"] == 640
    assert len(d["projection_matrix"]["data"]) == 12
    back = PinholeCamera.load(p)
    assert back.allclose(CAM, 1e-12) and back.name == "left"


def test_reads_opencv_filestorage(tmp_path):
    p = tmp_path / "out_camera_data.yml"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", CAM.K)
    fs.write("distortion_coefficients", CAM.dist.reshape(5, 1))
    fs.release()
    assert p.read_text().startswith("%YAML")
    assert load_camera(p).allclose(CAM, 1e-9)
    # the OpenCV 3/4 flavour with its non-standard "%YAML:1.0" directive
    old = tmp_path / "old.yml"
    old.write_text("%YAML:1.0\n---\n" + p.read_text().split("---\n", 1)[1])
    assert load_camera(old).allclose(CAM, 1e-9)


def test_reads_ros_camera_info_text(tmp_path):
    p = tmp_path / "ost.yaml"
    p.write_text(
        "image_width: 640\nimage_height: 480\ncamera_name: narrow_stereo\n"
        "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [536.07, 0, 342.37, 0, 536.02, 235.54, 0, 0, 1]\n"
        "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n"
        "  data: [-0.2651, -0.0467, 0.0018, -0.0003, 0.2523]\n"
        "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
    )
    c = load_camera(p)
    assert c.allclose(CAM, 1e-12) and c.name == "narrow_stereo"


def test_malformed_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_width: 640\ncamera_matrix: [1, 2\n")
    with pytest.raises(DatasetFormatError, match=r"bad\.yaml:\d+: invalid YAML"):
        load_camera(bad)
    nok = tmp_path / "nok.yaml"
    nok.write_text("image_width: 640\nimage_height: 480\n")
    with pytest.raises(DatasetFormatError, match="no camera matrix"):
        load_camera(nok)
    fish = tmp_path / "fish.yaml"  # equidistant is a FisheyeCamera; unknown models are errors
    fish.write_text(
        "image_width: 640\nimage_height: 480\ndistortion_model: kannala_brandt8\ncamera_matrix: {rows: 3, cols: 3, data: [1,0,0,0,1,0,0,0,1]}\n"
    )
    with pytest.raises(DatasetFormatError, match="kannala_brandt8"):
        load_camera(fish)
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text(
        "image_width: 640\nimage_height: 480\ncamera_matrix: {rows: 3, cols: 3, data: [1,0,0,0,1]}\n"
    )
    with pytest.raises(DatasetFormatError, match="rows x cols"):
        load_camera(wrong)
    with pytest.raises(InvalidInputError, match="not found"):
        load_camera(tmp_path / "missing.yaml")
    binf = tmp_path / "img.yaml"
    binf.write_bytes(bytes([0xFF, 0xD8, 0xFF, 0x00]))
    with pytest.raises(DatasetFormatError, match=r"img\.yaml"):
        load_camera(binf)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(50, 5000),
    st.floats(50, 5000),
    st.floats(0, 1),
    st.floats(0, 1),
    st.lists(st.floats(-1, 1), min_size=5, max_size=5),
    st.integers(1, 8000),
    st.integers(1, 8000),
)
def test_yaml_round_trip_property(fx, fy, u, v, dist, w, h):
    import tempfile
    from pathlib import Path

    cx, cy = u * w, v * h  # principal points inside the image (far outside ones are refused)
    cam = PinholeCamera([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dist, (w, h))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "c.yaml"
        cam.save(p)
        assert load_camera(p).allclose(cam, 0.0)
