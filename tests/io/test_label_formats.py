"""KITTI / YOLO / COCO / VOC labels on the real KITTI sample and the real COCO photos with
YOLO labels: readers, writers, round trips exact to each format's precision, conversions that
keep every box to 0.01 px, class maps and KITTI's filters."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.errors import DatasetFormatError, InvalidInputError
from robopercept.io.labels import read_labels, write_labels


@pytest.fixture(scope="module")
def kitti() -> Path:
    return need_dataset("kitti_labels")


@pytest.fixture(scope="module")
def coco128() -> Path:
    return need_dataset("coco128")


def _boxes(ds) -> dict[str, np.ndarray]:
    return {f.stem: f.boxes.xyxy for f in ds.frames}


def test_kitti_reads_every_object_dontcare_and_size(kitti: Path) -> None:
    ds = read_labels(kitti, "kitti")
    assert len(ds) == 30
    want = {"Car": 64, "Pedestrian": 12, "Cyclist": 5, "Truck": 5, "Van": 5, "Tram": 2, "Misc": 2}
    assert {k: v for k, v in ds.counts().items() if v} == want
    assert sum(len(f.ignore) for f in ds.frames) == 95
    sizes = {f.stem: f.size for f in ds.frames}
    assert all(s is not None for s in sizes.values())  # 14 from the PNGs, 16 from image_sizes.csv
    assert sizes["000000"] == (1224, 370) and sizes["000024"] == (1241, 376)
    f1 = next(f for f in ds.frames if f.stem == "000001")
    assert ds.classes[f1.boxes.class_id[0]] == "Truck"
    np.testing.assert_allclose(f1.boxes.xyxy[0], [599.41, 156.40, 629.75, 189.25])
    np.testing.assert_allclose(f1.boxes.data["location"][0], [0.47, 1.49, 69.44])


def test_kitti_written_back_is_byte_identical(kitti: Path, tmp_path: Path) -> None:
    ds = read_labels(kitti, "kitti")
    write_labels(ds, tmp_path, "kitti")
    for f in sorted((kitti / "training" / "label_2").glob("*.txt")):
        assert (tmp_path / "label_2" / f.name).read_text() == f.read_text(), f.name


def test_kitti_to_yolo_matches_the_worked_example_and_comes_back(
    kitti: Path, tmp_path: Path
) -> None:
    ds = read_labels(kitti, "kitti")
    write_labels(ds, tmp_path / "y", "yolo")
    first = (tmp_path / "y" / "labels" / "000001.txt").read_text().splitlines()[0].split()
    assert ds.classes[int(first[0])] == "Truck"
    np.testing.assert_allclose(
        [float(v) for v in first[1:]], [0.494831, 0.460867, 0.024428, 0.0876], atol=1e-6
    )
    back = read_labels(tmp_path / "y" / "labels", "yolo", images=kitti / "training" / "image_2")
    got = _boxes(back)
    orig = _boxes(ds)
    assert len(got) == 30  # 14 sized by their image, 16 by the image_sizes.csv write_yolo wrote
    err = max(np.abs(got[s] - orig[s]).max() for s in got if len(got[s]))
    assert err < 0.01, err


@pytest.mark.parametrize("via", ["coco", "voc"])
def test_kitti_through_coco_and_voc_keeps_boxes_and_dontcare(
    kitti: Path, tmp_path: Path, via: str
) -> None:
    ds = read_labels(kitti, "kitti")
    write_labels(ds, tmp_path / via, via)
    back = read_labels(tmp_path / via, via)
    nonzero = lambda d: {c: n for c, n in d.counts().items() if n}  # noqa: E731
    assert len(back) == 30 and nonzero(back) == nonzero(ds)
    orig = {f.stem: f for f in ds.frames}
    for f in back.frames:
        o = orig[f.stem]
        assert f.size == o.size
        names = [back.classes[c] for c in f.boxes.class_id]
        assert names == [ds.classes[c] for c in o.boxes.class_id]
        tol = 1e-9 if via == "coco" else 0.005  # VOC is written to 0.01 px
        np.testing.assert_allclose(f.boxes.xyxy, o.boxes.xyxy, atol=tol)
        np.testing.assert_allclose(f.ignore, o.ignore, atol=tol)


def test_written_coco_loads_in_pycocotools(kitti: Path, tmp_path: Path) -> None:
    coco_api = pytest.importorskip("pycocotools.coco")
    ds = read_labels(kitti, "kitti")
    (p,) = write_labels(ds, tmp_path, "coco")
    c = coco_api.COCO(str(p))
    assert len(c.getImgIds()) == 30 and len(c.getAnnIds(iscrowd=False)) == 95
    assert len(c.getAnnIds(iscrowd=True)) == 95
    ann = c.loadAnns(c.getAnnIds(iscrowd=False))[0]
    m = c.annToMask(ann)
    assert abs(int(m.sum()) - ann["area"]) <= 2 * (
        ann["bbox"][2] + ann["bbox"][3]
    )  # rasterised edge


def test_coco128_yolo_round_trips_exactly(coco128: Path, tmp_path: Path) -> None:
    ds = read_labels(coco128 / "labels" / "val2017", "yolo")
    assert len(ds) == 83 and ds.classes[0] == "person" and len(ds.classes) == 80
    assert sum(ds.counts().values()) == 707 and ds.counts()["person"] == 350
    write_labels(ds, tmp_path / "y", "yolo")
    write_labels(ds, tmp_path / "c", "coco")
    via = read_labels(tmp_path / "c", "coco")
    write_labels(via, tmp_path / "y2", "yolo")
    for f in sorted((coco128 / "labels" / "val2017").glob("*.txt")):
        want = [list(map(float, r.split())) for r in f.read_text().splitlines() if r.strip()]
        for d in ("y", "y2"):
            got = [
                list(map(float, r.split()))
                for r in (tmp_path / d / "labels" / f.name).read_text().splitlines()
            ]
            np.testing.assert_allclose(got, want, atol=1e-6, err_msg=f"{d}/{f.name}")
    same = sum(
        (tmp_path / "y" / "labels" / f.name).read_text() == f.read_text()
        for f in (coco128 / "labels" / "val2017").glob("*.txt")
    )
    assert same == 83  # %g: Ultralytics' own precision, so the text is the same


def test_class_map_and_kitti_filters(kitti: Path) -> None:
    from robopercept.io.labels import parse_class_map

    ds = read_labels(kitti, "kitti")
    m = parse_class_map(
        "Car=vehicle,Van=vehicle,Truck=vehicle,Tram=vehicle,Pedestrian=person,"
        "Person_sitting=person,Misc=-",
        ds.classes,
    )
    r = ds.remap(m)
    assert {k: v for k, v in r.counts().items() if v} == {"vehicle": 76, "person": 12, "Cyclist": 5}
    with pytest.raises(InvalidInputError, match="Bus not among"):
        parse_class_map("Bus=vehicle", ds.classes)
    truncated = sum(int(np.sum(f.boxes.data["truncated"] > 0.5)) for f in ds.frames)
    occluded = sum(int(np.sum(f.boxes.data["occluded"] > 1)) for f in ds.frames)
    f1, n1 = ds.filter(max_truncation=0.5)
    _, n2 = ds.filter(max_occlusion=1)
    assert n1 == truncated > 0 and n2 == occluded > 0
    assert sum(len(f.ignore) for f in f1.frames) == 95 + n1


def test_malformed_label_files_name_file_and_line(tmp_path: Path, coco128: Path) -> None:
    k = tmp_path / "k" / "label_2"
    k.mkdir(parents=True)
    (k / "000000.txt").write_text("Car 0.00 0 1.0 10 10 50\n")
    with pytest.raises(DatasetFormatError, match=r"000000.txt:1: expected 15 fields"):
        read_labels(tmp_path / "k", "kitti")
    (k / "000000.txt").write_text("Car 0.00 0 1.0 60 10 50 40 1 1 1 1 1 1 0\n")
    with pytest.raises(DatasetFormatError, match=r"000000.txt:1: not a box"):
        read_labels(tmp_path / "k", "kitti")
    y = tmp_path / "y"
    shutil.copytree(coco128 / "labels", y / "labels")
    shutil.copytree(coco128 / "images", y / "images")
    shutil.copy(coco128 / "classes.txt", y / "classes.txt")
    f = sorted((y / "labels" / "val2017").glob("*.txt"))[0]
    f.write_text(f.read_text() + "3 0.5 0.5 1.7 0.2\n")
    n = len(f.read_text().splitlines())
    with pytest.raises(DatasetFormatError, match=rf"{f.name}:{n}: expected values normalised"):
        read_labels(y / "labels" / "val2017", "yolo")
    (y / "images" / "val2017" / (f.stem + ".jpg")).unlink()
    f.write_text("0 0.5 0.5 0.1 0.1\n")
    with pytest.raises(DatasetFormatError, match="no image for this label file"):
        read_labels(y / "labels" / "val2017", "yolo")
    c = tmp_path / "c.json"
    c.write_text(
        json.dumps(
            {
                "images": [{"id": 1, "file_name": "a.jpg"}],
                "annotations": [{"image_id": 1, "category_id": 1, "bbox": [0, 0, -5, 5]}],
                "categories": [{"id": 1, "name": "x"}],
            }
        )
    )
    with pytest.raises(DatasetFormatError, match="not a box"):
        read_labels(c, "coco")
    v = tmp_path / "v"
    v.mkdir()
    (v / "a.xml").write_text("<annotation><object><name>x</name></object>")
    with pytest.raises(DatasetFormatError, match=r"a.xml: not valid XML"):
        read_labels(v, "voc")
    with pytest.raises(InvalidInputError, match="format: expected one of"):
        read_labels(v, "pascal")


def test_convert_and_show_cli_as_a_user_would(kitti: Path, tmp_path: Path, capsys) -> None:
    from robopercept.cli.main import main

    emb = tmp_path / "embedded"  # no SOURCE: the crossing sequence's truth boxes
    assert main(["convert", "--to", "voc", "--out", str(emb), "--quiet"]) == 0
    m = json.loads((emb / "metrics.json").read_text())
    assert (
        m["frames"] == 12
        and m["objects"] > 40
        and len(list((emb / "labels" / "Annotations").glob("*.xml"))) == 12
    )
    assert main(["convert", str(kitti), "--to", "coco", "--out", str(tmp_path / "x")]) == 2
    assert "--from FORMAT is needed" in capsys.readouterr().err

    out = tmp_path / "yolo"
    assert (
        main(
            [
                "convert",
                str(kitti),
                "--from",
                "kitti",
                "--to",
                "yolo",
                "--classes",
                "Van=Car,Misc=-",
                "--max-truncation",
                "0.5",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    m = json.loads((out / "metrics.json").read_text())
    assert (
        m["source_objects"] == 95
        and m["frames"] == 30
        and m["objects"] + m["objects_filtered"] == 93
    )
    assert len(list((out / "labels" / "labels").glob("*.txt"))) == 30
    assert (out / "examples").is_dir() and (out / "report.html").is_file()
    show = tmp_path / "show"
    assert (
        main(
            [
                "labels",
                "show",
                str(out / "labels" / "labels"),
                "--format",
                "yolo",
                "--images",
                str(kitti / "training" / "image_2"),
                "--out",
                str(show),
                "--quiet",
            ]
        )
        == 0
    )
    assert len(list((show / "frames").glob("*.png"))) == 14
    assert (
        main(
            ["convert", str(kitti), "--from", "kitti", "--to", "csv", "--out", str(tmp_path / "x")]
        )
        == 2
    )
    assert "--to" in capsys.readouterr().err
    assert (
        main(
            [
                "convert",
                str(kitti),
                "--from",
                "kitti",
                "--to",
                "coco",
                "--classes",
                "Bus=x",
                "--out",
                str(tmp_path / "x"),
            ]
        )
        == 2
    )
    assert "Bus" in capsys.readouterr().err and not (tmp_path / "x").exists()


def _tracklet_xml(objects: list[tuple[str, int, np.ndarray]], count: int | None = None) -> str:
    """KITTI raw's tracklet_labels.xml layout (Boost serialisation) for (type, first frame,
    poses (T, 6) tx ty tz rx ry rz)."""
    items = []
    for kind, first, poses in objects:
        ps = "".join(
            '<item class_id="3" tracking_level="0" version="2">'
            + "".join(
                f"<{k}>{v}</{k}>"
                for k, v in zip(("tx", "ty", "tz", "rx", "ry", "rz"), row, strict=True)
            )
            + "<state>1</state><occlusion>0</occlusion><occlusion_kf>0</occlusion_kf>"
            "<truncation>0</truncation><amt_occlusion>0.0</amt_occlusion><amt_occlusion_kf>-1</amt_occlusion_kf>"
            "<amt_border_l>0.0</amt_border_l><amt_border_r>0.0</amt_border_r><amt_border_kf>-1</amt_border_kf></item>\n"
            for row in poses
        )
        items.append(
            f'<item class_id="1" tracking_level="0" version="1"><objectType>{kind}</objectType>'
            f"<h>1.52</h><w>1.63</w><l>3.88</l><first_frame>{first}</first_frame>"
            f'<poses class_id="2" tracking_level="0" version="0"><count>{len(poses)}</count>'
            f"<item_version>2</item_version>\n{ps}</poses><finished>1</finished></item>\n"
        )
    n = len(objects) if count is None else count
    return (
        '<?xml version="1.0" encoding="UTF-8" standalone="yes" ?>\n<!DOCTYPE boost_serialization>\n'
        '<boost_serialization signature="serialization::archive" version="9">\n'
        f'<tracklets class_id="0" tracking_level="0" version="0"><count>{n}</count>'
        f"<item_version>1</item_version>\n{''.join(items)}</tracklets>\n</boost_serialization>\n"
    )


def test_kitti_raw_tracklets_become_trajectories(tmp_path: Path) -> None:
    from robopercept.io.labels import read_kitti_tracklets

    rng = np.random.default_rng(0)
    car = np.column_stack(
        [
            np.linspace(5, 9, 4),
            rng.normal(0, 1, 4),
            np.full(4, -0.8),
            np.zeros((4, 2)),
            np.linspace(-0.2, 0.4, 4),
        ]
    )
    ped = np.column_stack([rng.normal(0, 3, (3, 3)), np.zeros((3, 2)), np.full(3, 1.2)])
    p = tmp_path / "tracklet_labels.xml"
    p.write_text(_tracklet_xml([("Car", 0, car), ("Pedestrian", 7, ped)]))
    tr = read_kitti_tracklets(p)
    assert [t.object_type for t in tr] == ["Car", "Pedestrian"]
    assert np.allclose(tr[0].size, [1.52, 1.63, 3.88]) and tr[1].first_frame == 7
    np.testing.assert_allclose(tr[1].trajectory.stamp, [0.7, 0.8, 0.9])
    np.testing.assert_allclose(tr[0].trajectory.poses[:, :3], car[:, :3])
    q = tr[0].trajectory.poses[:, 3:]
    np.testing.assert_allclose(2 * np.arctan2(q[:, 2], q[:, 3]), car[:, 5], atol=1e-12)  # yaw rz
    stamps = np.arange(20) * 0.1037
    np.testing.assert_allclose(read_kitti_tracklets(p, stamps)[1].trajectory.stamp, stamps[7:10])
    p.write_text(_tracklet_xml([("Car", 0, car)], count=2))
    with pytest.raises(
        DatasetFormatError, match=r"tracklet_labels.xml: <count> '2' but 1 tracklet"
    ):
        read_kitti_tracklets(p)
    p.write_text(_tracklet_xml([("Car", 0, car)]).replace("<tx>5.0</tx>", "<tx>five</tx>"))
    with pytest.raises(DatasetFormatError, match="tracklet 0: a missing or non-numeric field"):
        read_kitti_tracklets(p)
    p.write_text("<tracklets><count>1</count>")
    with pytest.raises(DatasetFormatError, match="not valid XML"):
        read_kitti_tracklets(p)


def test_image_sizes_from_headers_equal_the_decoded_sizes(
    coco128: Path, kitti: Path, tmp_path: Path
) -> None:
    """image_size reads PNG/JPEG headers (no decoding); on the real photos, and on a JPEG with an
    EXIF rotation (which our decoder, like the header, does not apply), it equals the decoded size."""
    from PIL import Image

    from robopercept.io.labels import image_size
    from robopercept.io.video import read_image

    files = sorted((coco128 / "images" / "val2017").glob("*.jpg")) + sorted(
        (kitti / "training" / "image_2").glob("*.png")
    )
    ex = Image.Exif()
    ex[0x0112] = 6
    Image.fromarray(np.zeros((30, 50, 3), np.uint8)).save(
        tmp_path / "turned.jpg", exif=ex.tobytes()
    )
    (tmp_path / "cut.png").write_bytes(
        (files[-1]).read_bytes()[:20]
    )  # no full header: decoded, fails
    for f in [*files, tmp_path / "turned.jpg"]:
        img = read_image(f)[0]
        assert image_size(f) == (img.shape[1], img.shape[0]), f
    with pytest.raises(DatasetFormatError, match=r"cut\.png: cannot read the image"):
        image_size(tmp_path / "cut.png")


def _voc_frames(rng: np.random.Generator):
    """Frames with instance masks: discs, a ring around another object, touching shapes."""
    import cv2

    from robopercept.io.labels import LabelDataset, LabelFrame
    from robopercept.types import Detections

    frames = []
    for k in range(3):
        masks = []
        for _ in range(4 + k):
            m = np.zeros((90, 120), np.uint8)
            c = (int(rng.integers(10, 110)), int(rng.integers(10, 80)))
            cv2.ellipse(
                m, c, (int(rng.integers(4, 20)), int(rng.integers(4, 15))), 0, 0, 360, 1, -1
            )
            masks.append(m.astype(bool))
        ring = np.zeros((90, 120), np.uint8)
        cv2.circle(ring, (60, 45), 30, 1, 5)
        masks.append(ring.astype(bool))
        masks = np.stack(masks)
        for i in range(len(masks) - 1, 0, -1):  # VOC's objects do not overlap: later ones win
            masks[:i] &= ~masks[i]
        boxes = []
        for m in masks:
            yy, xx = np.nonzero(m)
            boxes.append([xx.min(), yy.min(), xx.max() + 1, yy.max() + 1])
        det = Detections(np.array(boxes, float), class_id=np.arange(len(masks)) % 2, mask=masks)
        frames.append(LabelFrame(f"{k:06d}.jpg", (120, 90), det))
    return LabelDataset(frames, ["block", "ring"], "memory")


def test_voc_instance_masks_round_trip_and_read_voc_s_own_layout(tmp_path: Path) -> None:
    """SegmentationObject PNGs: written with VOC's palette and object order, read back as the
    same masks; on VOC's own layout (void 255 borders, a difficult object) index k is the k-th
    <object> and void pixels are in no mask."""
    from PIL import Image

    ds = _voc_frames(np.random.default_rng(4))
    write_labels(ds, tmp_path / "voc", "voc")
    png = tmp_path / "voc" / "SegmentationObject" / "000001.png"
    with Image.open(png) as im:
        assert im.mode == "P" and im.getpalette()[3:6] == [128, 0, 0]  # VOC's colour 1
    back = read_labels(tmp_path / "voc", "voc")
    for a, b in zip(ds.frames, back.frames, strict=True):
        np.testing.assert_array_equal(a.boxes.xyxy, b.boxes.xyxy)
        np.testing.assert_array_equal(a.boxes.mask, b.boxes.mask)
    # VOC's own layout, by hand: object 2 is difficult (an ignore region), borders are void
    root = tmp_path / "own"
    (root / "Annotations").mkdir(parents=True)
    (root / "SegmentationObject").mkdir()
    objs = "".join(
        f"<object><name>{n}</name><difficult>{d}</difficult><bndbox><xmin>{x0}</xmin>"
        f"<ymin>2</ymin><xmax>{x0 + 9}</xmax><ymax>11</ymax></bndbox></object>"
        for n, d, x0 in (("cat", 0, 1), ("dog", 1, 21), ("cat", 0, 41))
    )
    size = "<size><width>60</width><height>20</height><depth>3</depth></size>"
    xml = f"<annotation><filename>a.jpg</filename>{size}{objs}</annotation>"
    (root / "Annotations" / "a.xml").write_text(xml)
    ids = np.zeros((20, 60), np.uint8)
    for k, x0 in enumerate((0, 20, 40), 1):
        ids[1:11, x0 : x0 + 10] = 255  # void border
        ids[2:10, x0 + 1 : x0 + 9] = k
    im = Image.fromarray(ids, mode="P")
    im.putpalette([0, 0, 0] * 256)
    im.save(root / "SegmentationObject" / "a.png")
    (f,) = read_labels(root, "voc").frames
    assert len(f.boxes) == 2 and len(f.ignore) == 1
    np.testing.assert_array_equal(f.boxes.mask, np.stack([ids == 1, ids == 3]))
    assert not (f.boxes.mask & (ids == 255)).any()
    # a PNG of another size than the XML's, or an RGB one, is refused naming the file
    Image.fromarray(ids[:, :50], mode="P").save(root / "SegmentationObject" / "a.png")
    with pytest.raises(DatasetFormatError, match=r"a\.png.*50x20"):
        read_labels(root, "voc")
    Image.fromarray(np.zeros((20, 60, 3), np.uint8)).save(root / "SegmentationObject" / "a.png")
    with pytest.raises(DatasetFormatError, match="mode RGB"):
        read_labels(root, "voc")
