"""Rendered COCO datasets: loadable by pycocotools, every mask equal to the rendered instance
mask, the same bytes for the same seed whatever the worker count; the CLI as a user runs it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robopercept.cli.main import main
from robopercept.io.labels.rle import rle_decode
from robopercept.sim.datasets.coco import write_dataset
from robopercept.sim.datasets.jenga import BLOCK, render_jenga

# pycocotools.mask warns on numpy 2 (its own code)
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def ds(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "a"
    write_dataset(out, 5, seed=7, workers=2)
    return out


def test_same_seed_same_bytes_whatever_the_workers(ds: Path, tmp_path: Path) -> None:
    other = tmp_path / "b"
    write_dataset(other, 5, seed=7, workers=1)
    assert (ds / "annotations.json").read_bytes() == (other / "annotations.json").read_bytes()
    for sub in ("images", "depth"):
        for f in sorted((ds / sub).iterdir()):
            assert f.read_bytes() == (other / sub / f.name).read_bytes(), f
    third = tmp_path / "c"
    write_dataset(third, 2, seed=8, workers=1)
    assert (third / "images" / "000000.png").read_bytes() != (
        ds / "images" / "000000.png"
    ).read_bytes()


def test_every_annotation_is_the_rendered_instance_mask(ds: Path) -> None:
    coco = pytest.importorskip("pycocotools.coco")
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        api = coco.COCO(str(ds / "annotations.json"))
    data = json.loads((ds / "annotations.json").read_text())
    assert len(api.getImgIds()) == 5 and len(api.getAnnIds()) == len(data["annotations"])
    for im in data["images"]:
        s = render_jenga(7, im["id"] - 1)
        anns = [a for a in data["annotations"] if a["image_id"] == im["id"]]
        assert len(anns) >= 12  # a tower of >= 8 levels shows many blocks
        for a in anns:
            m = rle_decode(a["segmentation"])
            assert np.array_equal(m, s.instance == a["truth"]["block"] + 1)
            assert np.array_equal(api.annToMask(api.anns[a["id"]]).astype(bool), m)
            assert a["area"] == int(m.sum()) and a["iscrowd"] == 0
            ys, xs = np.nonzero(m)
            assert a["bbox"] == [
                xs.min(),
                ys.min(),
                xs.max() - xs.min() + 1,
                ys.max() - ys.min() + 1,
            ]
            b = s.blocks[a["truth"]["block"]]
            assert a["truth"]["level"] == b.level and a["truth"]["push_m"] == pytest.approx(
                b.push, abs=1e-6
            )
        # depth is the rendered depth in mm where something was rendered
        import cv2

        d = cv2.imread(str(ds / im["depth_file"]), cv2.IMREAD_UNCHANGED)
        fin = np.isfinite(s.depth)
        assert d.dtype == np.uint16 and np.abs(d[fin] - s.depth[fin] * 1000).max() <= 0.5


def test_towers_are_physical() -> None:
    rng_levels = []
    for i in range(20):
        s = render_jenga(3, i, size=(160, 120))
        levels = sorted({b.level for b in s.blocks})
        assert levels == list(range(len(levels))) and 8 <= len(levels) <= 18
        rng_levels.append(len(levels))
        for b in s.blocks:  # centre height of its level, within the tower's footprint
            t = b.world_T_block.translation
            assert t[2] == pytest.approx((b.level + 0.5) * BLOCK[2])
            assert np.hypot(t[0], t[1]) < 0.08
    assert len(set(rng_levels)) > 3


def test_dataset_cli_as_a_user(tmp_path: Path, data_dir: Path) -> None:
    out = tmp_path / "d"
    assert main(["dataset", "--n", "2", "--size", "320x240", "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["images"] == 2 and m["instances"] > 20 and (out / "report.html").is_file()
    photos = data_dir / "coco_person_subset" / "images"
    if photos.is_dir():
        o2 = tmp_path / "p"
        argv = ["dataset", "--n", "2", "--size", "320x240", "--backgrounds", str(photos)]
        assert main([*argv, "--out", str(o2), "--quiet", "--seed", "1"]) == 0
    assert main(["dataset", "--n", "2", "--size", "320", "--out", str(tmp_path / "x")]) == 2
    empty = tmp_path / "empty"
    empty.mkdir()
    argv = ["dataset", "--n", "1", "--backgrounds", str(empty), "--out", str(tmp_path / "y")]
    assert main(argv) == 2
    assert not (tmp_path / "y").exists()


def _points_of(sample, m: np.ndarray) -> np.ndarray:
    """World points ``(N, 3)`` of the mask's pixels from the rendered depth."""
    ys, xs = np.nonzero(m)
    pc = sample.camera.unproject(np.c_[xs, ys].astype(float), sample.depth[ys, xs])
    return sample.world_T_camera.act(pc)


@pytest.mark.parametrize("scene", ["store", "facade"])
def test_store_and_facade_annotations_are_the_objects_they_name(scene: str, tmp_path: Path):
    """Each annotation's mask is its object's visible pixels: the rendered depth puts them on
    the named product box (store) or inside the named window of the facade plane; categories
    follow the object; pycocotools reads the file; the same seed gives the same bytes."""
    coco = pytest.importorskip("pycocotools.coco")
    import contextlib
    import io

    from robopercept.sim.datasets.scenes import _scenario, render_facade, render_store
    from robopercept.sim.products import product_boxes, product_class

    out = tmp_path / scene
    write_dataset(out, 6, scene=scene, seed=5, size=(320, 240))
    with contextlib.redirect_stdout(io.StringIO()):
        api = coco.COCO(str(out / "annotations.json"))
    data = json.loads((out / "annotations.json").read_text())
    cats = {c["id"]: c["name"] for c in data["categories"]}
    assert len(api.getImgIds()) == 6 and len(data["annotations"]) >= 6
    render = render_store if scene == "store" else render_facade
    n_checked = 0
    for im in data["images"]:
        s = render(5, im["id"] - 1, (320, 240))
        anns = [a for a in data["annotations"] if a["image_id"] == im["id"]]
        union = np.zeros((240, 320), int)
        for a in anns:
            m = rle_decode(a["segmentation"])
            assert np.array_equal(api.annToMask(api.anns[a["id"]]).astype(bool), m)
            assert a["area"] == int(m.sum()) >= 20
            union += m
            t = a["truth"]
            if scene == "store":
                box = product_boxes(_scenario("store"))[t["product"]]
                assert cats[a["category_id"]] == product_class(box)
                p = _points_of(s, m)
                c, sn = np.cos(box.yaw), np.sin(box.yaw)
                local = (p[:, :2] - box.center) @ np.array([[c, -sn], [sn, c]])
                inside = (np.abs(local) <= box.size / 2 + 0.01).all(1)
                inside &= (p[:, 2] >= box.z0 - 0.01) & (p[:, 2] <= box.z0 + box.height + 0.01)
                assert inside.mean() > 0.99, (t, inside.mean())
                n_checked += 1
            elif cats[a["category_id"]] == "window":
                target = _scenario("facade").targets[0]
                p = target.world_T_target.inverse().act(_points_of(s, m))
                half = np.array(t["size_m"]) / 2
                rel = np.abs(p[:, :2] - np.array(t["center_m"]))
                assert (rel <= half + 0.02).all(1).mean() > 0.99, t
                assert np.abs(p[:, 2]).max() < 0.05  # on the facade plane
                n_checked += 1
            else:
                assert cats[a["category_id"]] == "person" and 1.5 < t["height_m"] < 2.0
        assert union.max() <= 1  # visible masks do not overlap
    assert n_checked >= 6
    again = tmp_path / "again"
    write_dataset(again, 6, scene=scene, seed=5, size=(320, 240), workers=2)
    assert (out / "annotations.json").read_bytes() == (again / "annotations.json").read_bytes()
    assert (out / "images" / "000003.png").read_bytes() == (
        again / "images" / "000003.png"
    ).read_bytes()


def test_facade_people_occlude_windows_and_are_annotated() -> None:
    """Over 12 facade samples people appear as annotated objects beside the windows, and the
    instance image holds only those two categories."""
    from robopercept.sim.datasets.scenes import render_facade

    people = windows = 0
    for i in range(12):
        s = render_facade(2, i, (320, 240))
        cat = np.array([0] + [o.category_id for o in s.objects])
        people += int(np.sum(cat == 2))
        windows += int(np.sum(cat == 1))
        assert set(np.unique(cat[s.instance])) <= {0, 1, 2}
    assert people >= 5 and windows >= 30


def test_dataset_cli_other_scenes_and_unreadable_backgrounds(tmp_path: Path) -> None:
    """``robopercept dataset facade`` with a photo folder holding one corrupt file: the file is
    left out and counted, the run goes on; ``store`` counts instances per product class."""
    import cv2

    photos = tmp_path / "photos"
    photos.mkdir()
    sky = np.zeros((60, 80, 3), np.uint8)
    sky[:] = (230, 180, 120)
    cv2.imwrite(str(photos / "sky.png"), sky)
    (photos / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    out = tmp_path / "f"
    argv = ["dataset", "facade", "--n", "3", "--size", "320x240", "--backgrounds", str(photos)]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["backgrounds_used"] == 1 and m["backgrounds_unreadable"] == 1
    assert m["instances_window"] > 0 and "broken.jpg" in (out / "report.html").read_text()
    (photos / "sky.png").unlink()
    assert main([*argv, "--out", str(tmp_path / "g"), "--quiet"]) == 2  # nothing readable
    assert not (tmp_path / "g").exists()
    out = tmp_path / "s"
    assert (
        main(["dataset", "store", "--n", "3", "--size", "320x240", "--out", str(out), "--quiet"])
        == 0
    )
    m = json.loads((out / "metrics.json").read_text())
    cats = [k for k in m if k.startswith("instances_") and k != "instances_per_image_mean"]
    assert len(cats) >= 5 and sum(m[k] for k in cats if k != "instances_per_image_min") > 3


def test_polygon_segmentation_for_polygon_only_tools(ds: Path, tmp_path: Path) -> None:
    """--segmentation polygon: every annotation is outline polygons (or, for a part too thin,
    its RLE), pycocotools rasterises them close to the exact masks (median IoU >= 0.85, the
    half-pixel outline lost on blocks of a few hundred px), areas and boxes stay the mask's."""
    coco = pytest.importorskip("pycocotools.coco")
    import contextlib
    import io

    out = tmp_path / "poly"
    write_dataset(out, 5, seed=7, segmentation="polygon")
    with contextlib.redirect_stdout(io.StringIO()):
        api = coco.COCO(str(out / "annotations.json"))
    exact = json.loads((ds / "annotations.json").read_text())["annotations"]
    poly = json.loads((out / "annotations.json").read_text())["annotations"]
    assert len(poly) == len(exact)
    ious, n_poly = [], 0
    for a, b in zip(poly, exact, strict=True):
        assert a["area"] == b["area"] and a["bbox"] == b["bbox"]
        n_poly += isinstance(a["segmentation"], list)
        m = api.annToMask(api.anns[a["id"]]).astype(bool)
        e = rle_decode(b["segmentation"])
        ious.append((m & e).sum() / max((m | e).sum(), 1))
    assert n_poly >= 0.95 * len(poly)
    print(f"polygons: median IoU {np.median(ious):.3f}, {n_poly}/{len(poly)} as polygons")
    assert np.median(ious) >= 0.85, np.median(ious)
    with pytest.raises(Exception, match="rle or polygon"):
        write_dataset(tmp_path / "x", 1, segmentation="mesh")
