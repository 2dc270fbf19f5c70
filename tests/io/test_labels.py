"""Labels of photo folders (CMP XML, COCO JSON, YOLO txt) and the drone scored against them, run
as a user would: a folder of their own photos with their labels."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.cli.main import main
from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.io.labels import load_labels


def _copy(src_dir, names, dst):
    dst.mkdir(parents=True)
    for n in names:
        shutil.copy(src_dir / n, dst / n)
    return dst


def test_three_formats_give_pixel_boxes(tmp_path):
    coco = need_dataset("coco_person_subset")
    ls = load_labels(coco / "instances_person_subset.json")
    data = json.loads((coco / "instances_person_subset.json").read_text())
    im = data["images"][0]
    boxes, _ = ls.boxes_for(im["file_name"], (im["width"], im["height"]))
    ann = [a for a in data["annotations"] if a["image_id"] == im["id"] and not a["iscrowd"]]
    people = [a for a in ann if a["category_id"] == 1]
    assert len(boxes["person"]) == len(people)
    x, y, w, h = people[0]["bbox"]
    assert np.allclose(boxes["person"][0], [x, y, x + w, y + h])

    yolo = need_dataset("coco128") / "labels" / "val2017"
    ly = load_labels(yolo)
    assert ly.format == "yolo" and ly.has("000000000139.jpg")
    b, _ = ly.boxes_for("000000000139.jpg", (640, 426))
    assert "person" in b and "tv" in b  # names from coco128/classes.txt, two folders up
    assert np.all(b["person"][:, 2] > b["person"][:, 0])

    cmp_ = need_dataset("cmp_facade") / "base"
    lc = load_labels(cmp_)
    assert lc.format == "cmp" and len(lc) > 10
    w, _ = lc.boxes_for("cmp_b0001.jpg", (1000, 800))
    assert len(w["window"]) > 50


def test_malformed_labels_name_the_file_and_line(tmp_path):
    d = tmp_path / "y"
    d.mkdir()
    (d / "a.txt").write_text("0 0.5 0.5 0.2 0.2\n0 0.5 nan 0.1\n")
    ls = load_labels(d)
    with pytest.raises(DatasetFormatError, match=r"a\.txt.*2"):
        ls.boxes_for("a.jpg", (100, 100))
    (tmp_path / "bad.json").write_text('{"images": []}')
    with pytest.raises(DatasetFormatError, match="COCO"):
        load_labels(tmp_path / "bad.json")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InvalidInputError, match=r"no \.xml"):
        load_labels(tmp_path / "empty")
    with pytest.raises(InvalidInputError, match="expected a COCO"):
        load_labels(d / "a.txt")


def test_drone_on_a_photo_folder_scored_against_its_labels(tmp_path, capsys):
    cmp_ = need_dataset("cmp_facade") / "base"
    names = sorted(p.name for p in cmp_.glob("*.jpg"))[:4]
    photos = _copy(cmp_, names, tmp_path / "photos")
    labels = _copy(cmp_, [n.replace(".jpg", ".xml") for n in names], tmp_path / "xml")
    out = tmp_path / "out"
    argv = ["drone", str(photos), "--person", "none", "--labels", str(labels), "--out", str(out)]
    assert main([*argv, "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["labelled_frames"] == 4 and m["unlabelled_frames"] == 0
    assert m["window_labelled"] > 100
    assert 0.0 <= m["window_recall"] <= 1.0 and 0.0 <= m["window_precision"] <= 1.0
    assert m["meta"]["labels"].startswith("cmp:")
    assert not any(k.startswith("person_") for k in m)  # CMP labels have no people to score
    # people scored on COCO photos with COCO JSON labels; the labels may not be inside --out
    coco = need_dataset("coco_person_subset")
    pics = _copy(
        coco / "images",
        sorted(p.name for p in (coco / "images").glob("*.jpg"))[:3],
        tmp_path / "coco",
    )
    out2 = tmp_path / "out2"
    assert (
        main(
            [
                "drone",
                str(pics),
                "--labels",
                str(coco / "instances_person_subset.json"),
                "--out",
                str(out2),
                "--quiet",
            ]
        )
        == 0
    )
    m2 = json.loads((out2 / "metrics.json").read_text())
    assert m2["labelled_frames"] == 3 and m2["person_labelled"] >= 3
    assert 0.0 <= m2["person_frame_recall"] <= 1.0
    assert not any(k.startswith("window_") for k in m2)  # COCO has no window class
    assert main(["drone", "--labels", str(labels), "--out", str(tmp_path / "o3")]) == 2
    assert "simulated" in capsys.readouterr().err
