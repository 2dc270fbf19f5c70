"""YOLO datasets with splits: a data.yaml naming train/val (folders, lists of folders, .txt
lists of images) read as one dataset that knows each frame's split; split layouts written and
read back; KITTI -> YOLO with a --val split from the CLI, stable under added images."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml
from tests.conftest import need_dataset

from robopercept.cli.main import main
from robopercept.io.labels import assign_splits, read_labels
from robopercept.io.labels.yolo import read_yolo, write_yolo


def _linked_split_layout(root: Path, coco128: Path) -> dict[str, list[str]]:
    """coco128 as images/{train,val}/ + labels/{train,val}/ of symlinks (60 / rest)."""
    stems = sorted(p.stem for p in (coco128 / "labels" / "val2017").glob("*.txt"))
    parts = {"train": stems[:60], "val": stems[60:]}
    for sp, names in parts.items():
        for sub in ("images", "labels"):
            (root / sub / sp).mkdir(parents=True)
        for s in names:
            img = next((coco128 / "images" / "val2017").glob(s + ".*"))
            (root / "images" / sp / img.name).symlink_to(img)
            (root / "labels" / sp / f"{s}.txt").symlink_to(
                coco128 / "labels" / "val2017" / f"{s}.txt"
            )
    return parts


def test_data_yaml_splits_read_as_one_dataset(tmp_path: Path) -> None:
    coco128 = need_dataset("coco128")
    parts = _linked_split_layout(tmp_path / "ds", coco128)
    names = [n.strip() for n in (coco128 / "classes.txt").read_text().splitlines() if n.strip()]
    y = tmp_path / "ds" / "data.yaml"
    y.write_text(yaml.safe_dump({"path": ".", "train": "images/train", "val": ["images/val"],
                                 "names": dict(enumerate(names))}))  # fmt: skip
    ds = read_yolo(y)
    plain = read_labels(coco128 / "labels" / "val2017", "yolo")
    want = {f.stem: f.boxes.xyxy for f in plain.frames}
    assert len(ds.frames) == len(plain.frames) == 83 and ds.classes == plain.classes
    for f in ds.frames:
        assert f.split == ("train" if f.stem in parts["train"] else "val")
        assert np.allclose(f.boxes.xyxy, want[f.stem], atol=1e-9)
    assert len(read_yolo(y, split="val").frames) == 83 - 60
    # a split given as a .txt list of images (Ultralytics' other form)
    lst = tmp_path / "ds" / "val.txt"
    lst.write_text("".join(f"./images/val/{s}.jpg\n" for s in parts["val"]))
    y2 = tmp_path / "ds" / "list.yaml"
    y2.write_text(yaml.safe_dump({"path": ".", "val": "val.txt", "names": names}))
    assert {f.stem for f in read_yolo(y2).frames} == set(parts["val"])
    # written back split by split, read back equal (sizes from the written image_sizes.csv)
    write_yolo(ds, tmp_path / "out")
    back = read_yolo(tmp_path / "out" / "data.yaml")
    assert len(read_yolo(tmp_path / "out").frames) == len(back.frames)  # the folder: the same
    assert sorted((f.split, f.stem) for f in back.frames) == sorted(
        (f.split, f.stem) for f in ds.frames
    )
    got = {f.stem: f.boxes.xyxy for f in back.frames}
    assert all(np.abs(got[s] - want[s]).max(initial=0) < 0.01 for s in want)
    data = yaml.safe_load((tmp_path / "out" / "data.yaml").read_text())
    assert data["train"] == "images/train" and data["val"] == "images/val" and "test" not in data


def test_kitti_to_yolo_with_a_val_split_from_the_cli(tmp_path: Path) -> None:
    kitti = need_dataset("kitti_labels")
    out = tmp_path / "y"
    argv = ["convert", str(kitti), "--from", "kitti", "--to", "yolo", "--val", "0.3"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["frames_train"] + m["frames_val"] == m["frames"] == 30 and 3 <= m["frames_val"] <= 16
    back = read_yolo(out / "labels" / "data.yaml")
    src = read_labels(kitti, "kitti")
    want = {f.stem: f.boxes.xyxy for f in src.frames}
    assert sum(f.split == "val" for f in back.frames) == m["frames_val"]
    for f in back.frames:
        assert np.abs(f.boxes.xyxy - want[f.stem]).max(initial=0) < 0.01
    # the split of a frame depends on its name and the seed, not on the other frames
    half = read_labels(kitti, "kitti")
    half.frames = half.frames[::2]
    assign_splits(half, 0.3, 0.0, seed=0)
    full = {f.stem: f.split for f in back.frames}
    assert all(full[f.stem] == f.split for f in half.frames)
    assert main([*argv, "--to", "coco", "--out", str(tmp_path / "c"), "--quiet"]) == 2
