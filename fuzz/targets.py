"""Fuzz targets: every file reader, fed arbitrary bytes.

A target writes the bytes to a file (or replaces one file of an otherwise valid dataset folder:
the first byte chooses which) and calls the reader. The only acceptable failure is a
:class:`robopercept.errors.RoboperceptError` (a named, user-facing error); anything else — a
``KeyError``, ``IndexError``, ``UnicodeDecodeError``, a NumPy or OpenCV error, a segfault, a
hang — is a defect. Seeds are small valid files written here (the project never ships the
shared datasets).

Used by ``fuzz/run.py`` (atheris, coverage-guided, ``make fuzz``) and by
``tests/test_fuzz_regressions.py`` (replays the seeds and every kept crash reproducer).
"""

from __future__ import annotations

import contextlib
import json
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robopercept.core.errors import RoboperceptError

__all__ = ["TARGETS", "Target", "run_one"]


@dataclass
class Target:
    """One reader under test: ``files`` are the names of the folder's files that the fuzzed
    bytes may replace (``files[data[0] % len(files)]``; one file: all the bytes); ``base``
    builds the valid folder around them; ``read`` calls the reader on the folder."""

    name: str
    files: tuple[str, ...]
    read: Callable[[Path], object]
    base: Callable[[Path], None] = lambda d: None
    seeds: list[bytes] = field(default_factory=list)


def _write(d: Path, files: dict[str, str | bytes]) -> None:
    for name, text in files.items():
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(text.encode() if isinstance(text, str) else text)


# -- MOTChallenge ---------------------------------------------------------------------------
_GT = "1,1,10,20,30,60,1,-1,-1,-1\n1,2,100,50,20,40,1,-1,-1,-1\n2,1,12,21,30,60,1,-1,-1,-1\n"
_DET = "1,-1,10.5,20,30,60,63.2,-1,-1,-1\n2,-1,99,50,22,41,0.7,-1,-1,-1\n"
_SEQINFO = "[Sequence]\nname=S\nimDir=img1\nframeRate=7\nseqLength=2\nimWidth=768\nimHeight=576\nimExt=.jpg\n"


def _read_mot(d: Path) -> object:
    from robopercept.io.motchallenge import read_mot

    return read_mot(d / "gt.txt")


def _read_seqinfo(d: Path) -> object:
    from robopercept.io.motchallenge import read_seqinfo

    return read_seqinfo(d / "seqinfo.ini")


def _mot_frames() -> dict[str, str | bytes]:
    import cv2

    img = np.zeros((576 // 8, 768 // 8, 3), np.uint8)
    jpg = cv2.imencode(".jpg", img)[1].tobytes()
    return {"img1/000001.jpg": jpg, "img1/000002.jpg": jpg}


def _read_mot_folder(d: Path) -> object:
    """The whole MOTChallenge sequence path: open_source + evaluation against gt."""
    from robopercept.eval.mot import evaluate_mot
    from robopercept.io.video import open_source

    src = open_source(d)
    if src.gt is not None and src.det is not None:
        evaluate_mot(src.gt, src.det)
    return src


# -- TUM, CSV ---------------------------------------------------------------------------------
_TUM = "# t x y z qx qy qz qw\n0.0 0 0 0 0 0 0 1\n0.5 1 0.5 0 0 0 0.2474 0.9689\n1.0 2 1 0 0 0 0.4794 0.8776\n"
_CSV = "t,v,w\n0.0,0.5,0.1\n0.1,0.5,0.1\n0.2,0.4,-0.2\n"
_TABLE = "# a b c\n0 1 2\n0.5 1.5 2.5\n1 2 3\n"


def _read_tum(d: Path) -> object:
    from robopercept.io.tum import read_tum

    t = read_tum(d / "traj.tum")
    read_tum(d / "traj.tum", planar=True)
    return t


def _read_csv(d: Path) -> object:
    from robopercept.io.csvtable import read_numeric_csv

    return read_numeric_csv(d / "table.csv", ("t", "v", "w"))


def _read_table(d: Path) -> object:
    from robopercept.io.csvtable import read_numeric_table

    return read_numeric_table(d / "table.dat", 3)


# -- MRCLAM ------------------------------------------------------------------------------------
_MRCLAM = {
    "Barcodes.dat": "# Subject #    Barcode #\n1 5\n2 14\n6 90\n7 27\n",
    "Landmark_Groundtruth.dat": "# Subject x y sdx sdy\n6 1.0 2.0 0.001 0.001\n7 3.0 -1.0 0.001 0.001\n",
    "Robot1_Odometry.dat": "".join(f"{0.02 * k:.2f} 0.2 0.05\n" for k in range(40)),
    "Robot1_Measurement.dat": "0.1 90 2.1 0.02\n0.3 27 3.3 -0.01\n0.5 90 2.0 0.03\n0.52 14 1.0 0.1\n",
    "Robot1_Groundtruth.dat": "".join(
        f"{0.02 * k:.2f} {0.004 * k:.4f} 0 {0.001 * k:.4f}\n" for k in range(40)
    ),
}


def _read_mrclam(d: Path) -> object:
    from robopercept.io.datasets.mrclam import load_mrclam

    return load_mrclam(d, 1)


# -- Victoria Park ------------------------------------------------------------------------------
_VP = (
    "ODOMETRY 0 1 0.1 0 0.01 0.0001 0 0 4e-06 0 4e-06\n"
    "LANDMARK 1 5 11.5 -3.2 0.4 0 0.4\n"
    "ODOMETRY 1 2 0.1 0.001 0.02 0.0001 0 0 4e-06 0 4e-06\n"
    "LANDMARK 2 5 11.4 -3.1 0.4 0 0.4\n"
    "ODOMETRY 2 3 0.12 0 0.0 0.0001 0 0 4e-06 0 4e-06\n"
)


def _read_victoria(d: Path) -> object:
    from robopercept.io.datasets.victoria_park import load_victoria_park

    return load_victoria_park(d)


# -- YAML: worlds and cameras -------------------------------------------------------------------
def _scenario_text(name: str) -> str:
    import robopercept.sim

    return (Path(robopercept.sim.__file__).parent / "scenarios" / f"{name}.yaml").read_text()


_CAMERA = """image_width: 640
image_height: 480
camera_name: cam
camera_matrix: {rows: 3, cols: 3, data: [500.0, 0.0, 319.5, 0.0, 500.0, 239.5, 0.0, 0.0, 1.0]}
distortion_model: plumb_bob
distortion_coefficients: {rows: 1, cols: 5, data: [-0.1, 0.01, 0.0, 0.0, 0.0]}
"""


def _read_world(d: Path) -> object:
    from robopercept.sim.world import load_world

    return load_world(d / "world.yaml")


def _read_camera(d: Path) -> object:
    from robopercept.camera.yaml_io import load_camera

    return load_camera(d / "camera.yaml")


# -- simulated runs -----------------------------------------------------------------------------
_SIM_FILES = (
    "meta.json",
    "camera.yaml",
    "groundtruth.tum",
    "odometry.csv",
    "landmarks.csv",
    "measurements.csv",
    "panoramas.npz",
)
_SIM_CACHE: dict[str, dict[str, bytes]] = {}


def _sim_files() -> dict[str, bytes]:
    """A small simulated run (15 steps, made once per process)."""
    if not _SIM_CACHE:
        from robopercept.pipelines.simulation import run_simulation

        with tempfile.TemporaryDirectory() as tmp:
            run_simulation(None, out=Path(tmp) / "run", steps=15)
            _SIM_CACHE["run"] = {
                f.name: f.read_bytes() for f in (Path(tmp) / "run").iterdir() if f.is_file()
            }
    return _SIM_CACHE["run"]


def _sim_base(d: Path) -> None:
    _write(d, {k: v for k, v in _sim_files().items() if not k.endswith(".html")})


def _read_sim(d: Path) -> object:
    from robopercept.io.datasets.simulated import load_simulated

    return load_simulated(d)


# -- labels -------------------------------------------------------------------------------------
_COCO = json.dumps(
    {
        "images": [{"id": 1, "file_name": "a.jpg", "width": 64, "height": 48}],
        "annotations": [
            {"id": 1, "image_id": 1, "category_id": 1, "bbox": [1, 2, 10, 20], "iscrowd": 0},
            {"id": 2, "image_id": 1, "category_id": 1, "bbox": [30, 2, 10, 20], "iscrowd": 1},
        ],
        "categories": [{"id": 1, "name": "person"}],
    }
)
_YOLO = {"classes.txt": "person\nwindow\n", "a.txt": "0 0.5 0.5 0.2 0.4\n1 0.1 0.1 0.05 0.05\n"}
_YOLO_YAML = {"data.yaml": "names: {0: person, 1: window}\n", "a.txt": "0 0.5 0.5 0.2 0.4\n"}
_CMP = """<annotation>
<object><points><x>0.1</x><x>0.4</x><y>0.2</y><y>0.6</y></points><label>3</label></object>
<object><points><x>0.5</x><x>0.7</x><y>0.1</y><y>0.3</y></points><label>10</label></object>
</annotation>
"""


def _boxes_of(ls: object) -> object:
    for name in ("a", "a.jpg"):
        for cls in ("person", "window"):
            if ls.has(cls):  # type: ignore[attr-defined]
                ls.boxes_for(name, (64, 48))  # type: ignore[attr-defined]
    return ls


def _read_coco(d: Path) -> object:
    from robopercept.io.labels import load_labels

    return _boxes_of(load_labels(d / "labels.json"))


def _read_labels_dir(d: Path) -> object:
    from robopercept.io.labels import load_labels

    return _boxes_of(load_labels(d))


# -- images -----------------------------------------------------------------------------------------
def _png_seed() -> bytes:
    import cv2

    img = (np.arange(8 * 6 * 3) % 251).astype(np.uint8).reshape(6, 8, 3)
    return cv2.imencode(".png", img)[1].tobytes()


def _jpg_seed() -> bytes:
    import cv2

    img = (np.arange(16 * 12 * 3) % 251).astype(np.uint8).reshape(12, 16, 3)
    return cv2.imencode(".jpg", img)[1].tobytes()


def _read_image(d: Path) -> object:
    from robopercept.io.video import read_image

    img, _ = read_image(d / "image.png")
    return img


# -- laser logs, relations, pose graphs, force recordings ----------------------------------------
def _carmen_seed() -> str:
    r = " ".join(f"{1 + 0.01 * i:.2f}" for i in range(180))
    lines = ["PARAM robot_frontlaser_offset 0.0 0 h 0", "ODOM 0 0 0 0 0 0 10.0 h 0"]
    for k in range(3):
        lines.append(f"FLASER 180 {r} {0.1 * k} 0 0 {0.1 * k} 0 0 {10.0 + k} h {k}")
        lines.append(f"ODOM {0.1 * k} 0 0 0 0 0 {10.5 + k} h {k}")
    lines.append(
        "ROBOTLASER1 0 -1.5708 3.1416 0.0175 81.9 0.01 0 3 1.0 1.1 1.2 0 0 0 0 0 0 0 0 0 0 0 0 14.0 h 4"
    )
    return "\n".join(lines) + "\n"


_RELATIONS = "10.0 11.0 0.1 0 0 0 0 0.01\n10.0 12.0 0.2 0 0 0 0 0\n"
_G2O = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nFIX 0\n"
_TORO = "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 1 0 1 1 0 0\n"
_FORCE = "stamp,count,status,newtons,push\n0.00,3277,0,,p\n0.01,3300,2,,p\n0.02,3400,0,,p\n"


def _read_carmen(d: Path) -> object:
    from robopercept.io.carmen import read_carmen

    log = read_carmen(d / "log.log")
    return log.odometry_increments()


def _read_relations(d: Path) -> object:
    from robopercept.eval.relations import relation_errors
    from robopercept.io.relations import read_relations

    rel = read_relations(d / "a.relations")
    return relation_errors(np.array([10.0, 11.0, 12.0]), np.zeros((3, 3)), rel).summary()


def _read_pose_graph(d: Path) -> object:
    from robopercept.io.posegraph import read_pose_graph

    return read_pose_graph(d / "g.g2o")


def _read_force(d: Path) -> object:
    from robopercept.sensors.stream import ReplayStream

    return list(ReplayStream(d / "force.csv"))


def _h5_seed() -> bytes:
    import io

    import h5py

    buf = io.BytesIO()
    with h5py.File(buf, "w") as f:
        for k in ("tip_pose", "object_pose", "ft_wrench"):
            f[k] = np.column_stack([np.arange(5.0) * 0.004, np.ones((5, 3))])
    return buf.getvalue()


def _read_mit_push(d: Path) -> object:
    from robopercept.io.datasets.mit_push import read_mit_push

    r = read_mit_push(d / "push.h5")
    return r.motion_onset(), r.force


_KITTI = (
    "Truck 0.00 0 -1.57 599.41 156.40 629.75 189.25 2.85 2.63 12.34 0.47 1.49 69.44 -1.56\n"
    "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10\n"
)
_KITTI_CALIB = "".join(
    f"{k}: "
    + " ".join(
        ["7.2e+02", "0", "6.0e+02", "0", "0", "7.2e+02", "1.7e+02", "0", "0", "0", "1", "0"][:n]
    )
    + "\n"
    for k, n in (("P0", 12), ("P1", 12), ("P2", 12), ("P3", 12), ("R0_rect", 9))
)
_VOC = """<annotation><filename>a.jpg</filename><size><width>64</width><height>48</height></size>
<object><name>person</name><truncated>0</truncated><difficult>0</difficult>
<bndbox><xmin>2</xmin><ymin>3</ymin><xmax>20</xmax><ymax>40</ymax></bndbox></object>
<object><name>car</name><difficult>1</difficult>
<bndbox><xmin>30</xmin><ymin>3</ymin><xmax>60</xmax><ymax>20</ymax></bndbox></object>
</annotation>
"""


def _read_kitti(d: Path) -> object:
    from robopercept.io.labels import read_kitti, read_kitti_calib

    read_kitti_calib(d / "calib" / "000000.txt")
    return read_kitti(d)


_TRACKLETS = (
    '<?xml version="1.0" encoding="UTF-8" standalone="yes" ?>\n'
    '<boost_serialization signature="serialization::archive" version="9">'
    "<tracklets><count>1</count><item_version>1</item_version><item>"
    "<objectType>Car</objectType><h>1.5</h><w>1.6</w><l>3.9</l><first_frame>2</first_frame>"
    "<poses><count>2</count><item_version>2</item_version>"
    "<item><tx>5</tx><ty>1</ty><tz>-0.8</tz><rx>0</rx><ry>0</ry><rz>0.1</rz><state>1</state>"
    "<occlusion>0</occlusion><truncation>0</truncation></item>"
    "<item><tx>6</tx><ty>1</ty><tz>-0.8</tz><rx>0</rx><ry>0</ry><rz>0.2</rz><state>1</state>"
    "<occlusion>1</occlusion><truncation>0</truncation></item>"
    "</poses><finished>1</finished></item></tracklets></boost_serialization>\n"
)


def _read_tracklets(d: Path) -> object:
    from robopercept.io.labels import read_kitti_tracklets

    return read_kitti_tracklets(d / "tracklet_labels.xml")


def _read_voc(d: Path) -> object:
    from robopercept.io.labels import read_voc

    return read_voc(d)


def _read_coco_instances(d: Path) -> object:
    from robopercept.io.labels import read_coco

    return read_coco(d / "instances.json")


def _read_yolo_seg(d: Path) -> object:
    from robopercept.io.labels import read_yolo

    return read_yolo(d / "labels", images=d / "images")


_YOLO_SEG = {
    "labels/a.txt": "0 0.1 0.1 0.5 0.1 0.5 0.6\n1 0.5 0.5 0.2 0.4\n",
    "classes.txt": "person\nwindow\n",
}


def _yolo_seg_base(d: Path) -> None:
    _write(d, _YOLO_SEG)
    (d / "images").mkdir(exist_ok=True)
    (d / "images" / "a.png").write_bytes(_png_seed())


def _indexed(files: dict[str, str | bytes]) -> list[bytes]:
    """One seed per file: its index byte, then its valid content."""
    out = []
    for k, (_name, text) in enumerate(files.items()):
        out.append(bytes([k]) + (text.encode() if isinstance(text, str) else text))
    return out


def _make_targets() -> dict[str, Target]:
    mrclam_files = tuple(_MRCLAM)
    yolo_files = tuple(_YOLO)
    mot_folder = {"gt/gt.txt": _GT, "det/det.txt": _DET, "seqinfo.ini": _SEQINFO}
    t = [
        Target("mot", ("gt.txt",), _read_mot, seeds=[_GT.encode(), _DET.encode()]),
        Target("seqinfo", ("seqinfo.ini",), _read_seqinfo, seeds=[_SEQINFO.encode()]),
        Target(
            "mot_folder",
            tuple(mot_folder),
            _read_mot_folder,
            lambda d: _write(d, {**mot_folder, **_mot_frames()}),
            _indexed(mot_folder),
        ),
        Target("tum", ("traj.tum",), _read_tum, seeds=[_TUM.encode()]),
        Target("csv", ("table.csv",), _read_csv, seeds=[_CSV.encode()]),
        Target("table", ("table.dat",), _read_table, seeds=[_TABLE.encode()]),
        Target(
            "mrclam",
            mrclam_files,
            _read_mrclam,
            lambda d: _write(d, _MRCLAM),
            _indexed(_MRCLAM),
        ),
        Target("victoria_park", ("victoria_park.txt",), _read_victoria, seeds=[_VP.encode()]),
        Target(
            "world_yaml",
            ("world.yaml",),
            _read_world,
            seeds=[_scenario_text(n).encode() for n in ("office", "store", "facade")],
        ),
        Target("camera_yaml", ("camera.yaml",), _read_camera, seeds=[_CAMERA.encode()]),
        Target("sim_run", _SIM_FILES, _read_sim, _sim_base),
        Target("coco", ("labels.json",), _read_coco, seeds=[_COCO.encode()]),
        Target(
            "yolo",
            yolo_files,
            _read_labels_dir,
            lambda d: _write(d, _YOLO),
            _indexed(_YOLO),
        ),
        Target(
            "yolo_yaml",
            tuple(_YOLO_YAML),
            _read_labels_dir,
            lambda d: _write(d, _YOLO_YAML),
            _indexed(_YOLO_YAML),
        ),
        Target("cmp_xml", ("a.xml",), _read_labels_dir, seeds=[_CMP.encode()]),
        Target(
            "kitti",
            ("label_2/000000.txt", "calib/000000.txt"),
            _read_kitti,
            lambda d: _write(d, {"label_2/000000.txt": _KITTI, "calib/000000.txt": _KITTI_CALIB}),
            _indexed({"label_2/000000.txt": _KITTI, "calib/000000.txt": _KITTI_CALIB}),
        ),
        Target("voc", ("a.xml",), _read_voc, seeds=[_VOC.encode()]),
        Target(
            "kitti_tracklets",
            ("tracklet_labels.xml",),
            _read_tracklets,
            seeds=[_TRACKLETS.encode()],
        ),
        Target("coco_instances", ("instances.json",), _read_coco_instances, seeds=[_COCO.encode()]),
        Target("yolo_seg", tuple(_YOLO_SEG), _read_yolo_seg, _yolo_seg_base, _indexed(_YOLO_SEG)),
        Target("image", ("image.png",), _read_image, seeds=[_png_seed(), _jpg_seed()]),
        Target("carmen", ("log.log",), _read_carmen, seeds=[_carmen_seed().encode()]),
        Target("relations", ("a.relations",), _read_relations, seeds=[_RELATIONS.encode()]),
        Target("pose_graph", ("g.g2o",), _read_pose_graph, seeds=[_G2O.encode(), _TORO.encode()]),
        Target("force_csv", ("force.csv",), _read_force, seeds=[_FORCE.encode()]),
        Target("mit_push", ("push.h5",), _read_mit_push, seeds=[_h5_seed()]),
    ]
    return {x.name: x for x in t}


TARGETS = _make_targets()


def sim_seeds() -> list[bytes]:
    """The simulated run's files as seeds (built lazily: it runs the simulator)."""
    files = _sim_files()
    return [bytes([k]) + files[name] for k, name in enumerate(_SIM_FILES)]


def run_one(target: Target, data: bytes, workdir: Path) -> None:
    """Run ``target`` on ``data`` in a fresh ``workdir``; re-raises anything but a
    :class:`RoboperceptError`."""
    if workdir.exists():
        shutil.rmtree(workdir)
    workdir.mkdir(parents=True)
    target.base(workdir)
    if len(target.files) == 1:
        name, body = target.files[0], data
    else:
        if not data:
            return
        name, body = target.files[data[0] % len(target.files)], data[1:]
    p = workdir / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(body)
    with contextlib.suppress(RoboperceptError):
        target.read(workdir)
