import cv2
import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.core.errors import InvalidInputError, ShapeError
from robopercept.vision.background import BackgroundModel
from robopercept.vision.blobs import BlobFilter, find_blobs
from robopercept.vision.color import HsvRange, blur, hsv_mask, learn_hsv_range


def _hue_strip():
    hsv = np.zeros((10, 180, 3), np.uint8)
    hsv[..., 0] = np.arange(180)[None, :]
    hsv[..., 1:] = 220
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


def test_hue_wraparound_and_learnt_range():
    img = _hue_strip()
    red = hsv_mask(img, HsvRange(170, 10))
    cols = np.flatnonzero(red[0])
    assert set(cols) == set(range(0, 11)) | set(range(170, 180))
    sample = np.zeros(img.shape[:2], bool)
    sample[:, 172:180] = True
    sample[:, 0:6] = True
    r = learn_hsv_range(img, sample, margin=2)
    assert r.wraps
    learnt = np.flatnonzero(hsv_mask(img, r)[0])
    assert {0, 5, 175} <= set(learnt) and 60 not in learnt and 120 not in learnt
    g = learn_hsv_range(img[:, 55:65])
    assert not g.wraps and g.hue_lo <= 55 and g.hue_hi >= 64
    with pytest.raises(InvalidInputError, match="greyscale"):
        hsv_mask(np.zeros((4, 4), np.uint8), r)
    with pytest.raises(InvalidInputError, match="odd"):
        blur(img, ksize=4)
    with pytest.raises(InvalidInputError):
        HsvRange(200, 10)


def test_blob_splitting_of_touching_discs():
    m = np.zeros((100, 160), np.uint8)
    cv2.circle(m, (50, 50), 30, 1, -1)
    cv2.circle(m, (105, 50), 30, 1, -1)  # overlaps the first disc
    mask = m.astype(bool)
    assert len(find_blobs(mask)) == 1
    split = find_blobs(mask, split=True)
    assert len(split) == 2
    cx = np.sort(split.data["centroid"][:, 0])
    assert abs(cx[0] - 47) < 6 and abs(cx[1] - 108) < 6
    small = find_blobs(mask, BlobFilter(min_area=1e5))
    assert len(small) == 0
    with pytest.raises(InvalidInputError, match="bool"):
        find_blobs(m)


def test_background_models_on_pets():
    d = need_dataset("pets2009_s3mf1")
    from robopercept.io.motchallenge import read_mot

    gt = read_mot(d / "gt" / "gt.txt")
    by = gt.by_frame()
    frames = [cv2.imread(str(d / "img" / f"frame_{f:04d}.jpg")) for f in range(1, 108)]
    recalls = {}
    settings = {
        "mean": (30, 25.0),
        "median": (30, 25.0),
        "mog2": (200, 9.0),
        "mog": (200, 16.0),
        "cnt": (30, 16.0),
    }
    for method, (n, th) in settings.items():
        bg = BackgroundModel(method, n=n, threshold=th)
        hit = total = 0
        for f, img in enumerate(frames, 1):
            fg = bg.apply(img)
            assert fg.shape == img.shape[:2] and fg.dtype == bool
            if f < 40:
                continue
            for k in by.get(f, []):
                x1, y1, x2, y2 = gt.xyxy[k].astype(int)
                total += 1
                hit += fg[max(y1, 0) : y2, max(x1, 0) : x2].mean() > 0.15
        recalls[method] = hit / total
    print({k: round(v, 3) for k, v in recalls.items()})
    # blobs of the MOG2 mask matched to the people boxes (IoU >= 0.3; groups of people merge)
    from robopercept.types.boxes import box_iou
    from robopercept.vision.blobs import BlobFilter

    bg = BackgroundModel("mog2", n=200, threshold=9.0)
    hit = total = 0
    for f, img in enumerate(frames, 1):
        blobs = find_blobs(bg.apply(img), BlobFilter(min_area=150))
        if f >= 40 and f in by:
            g = gt.xyxy[by[f]]
            iou = box_iou(g, blobs.xyxy)
            hit += int(np.sum(iou.max(axis=1, initial=0) >= 0.3))
            total += len(g)
    blob_recall = hit / total
    print({"blob_recall_iou0.3": round(blob_recall, 3)})
    assert blob_recall >= 0.75  # measured 0.826
    # fraction of ground-truth people (frames 40+) with >= 15 % foreground in their box
    assert recalls["mean"] >= 0.95 and recalls["median"] >= 0.95 and recalls["cnt"] >= 0.95
    assert recalls["mog2"] >= 0.9 and recalls["mog"] >= 0.7


def test_background_model_errors() -> None:
    """Error paths need no dataset."""
    frame = np.full((48, 64, 3), 90, np.uint8)
    with pytest.raises(InvalidInputError, match="method"):
        BackgroundModel("vibe")
    bg = BackgroundModel("mean")
    bg.apply(frame)
    with pytest.raises(InvalidInputError, match="like the previous frames"):
        bg.apply(frame[:20])
    with pytest.raises(ShapeError):
        bg.apply(np.zeros((10, 10, 4), np.uint8))
    with pytest.raises(InvalidInputError, match="0x0"):
        BackgroundModel("mean").apply(np.zeros((0, 0), np.uint8))


def test_hsv_range_needs_integers():
    from robopercept.vision.color import HsvRange

    with pytest.raises(InvalidInputError, match=r"HsvRange.hue_lo: expected an integer"):
        HsvRange((0, 10), 20)  # type: ignore[arg-type]


def _blobs_one_by_one(mask, prior):
    n, labels, stats, cents = cv2.connectedComponentsWithStats(
        mask.astype(np.uint8), connectivity=8
    )
    rows = []
    for i in range(1, n):
        x, y, w, h, a = stats[i]
        cs, _ = cv2.findContours(
            (labels == i).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
        )
        circ = 4 * np.pi * a / max(sum(cv2.arcLength(c, True) for c in cs), 1.0) ** 2
        if (
            prior.min_area <= a <= prior.max_area
            and prior.min_aspect <= w / h <= prior.max_aspect
            and a / (w * h) >= prior.min_fill
            and circ >= prior.min_circularity
        ):
            rows.append([x, y, x + w, y + h, a, *cents[i], min(circ, 1.0)])
    return np.array(rows).reshape(-1, 8)


def test_blob_statistics_equal_tracing_each_blob_alone(monkeypatch):
    """find_blobs labels without OpenCV's statistics and traces the whole mask once (blobs inside
    another's hole in a further pass); its boxes, areas, centroids and circularities equal the
    one-blob-at-a-time reference, on both of its paths for areas (moments inside the boxes of a
    few blobs, OpenCV's statistics pass for many), with blobs nested two deep and on the border."""
    from robopercept.vision.blobs import BlobFilter, find_blobs

    rng = np.random.default_rng(3)
    noise = cv2.dilate((rng.random((240, 320)) < 0.004).astype(np.uint8), np.ones((5, 5), np.uint8))
    ring = np.zeros((120, 160), np.uint8)
    cv2.circle(ring, (80, 60), 50, 1, 6)
    cv2.circle(ring, (80, 60), 25, 1, 4)  # a ring inside the ring's hole
    cv2.circle(ring, (80, 60), 8, 1, -1)  # and a disc inside that one's
    cv2.rectangle(ring, (2, 2), (30, 20), 1, -1)
    few = np.zeros((480, 640), np.uint8)
    few[180:300, 240:400] = ring
    cv2.rectangle(few, (0, 0), (40, 25), 1, -1)  # on the top-left border
    cv2.ellipse(few, (639, 300), (30, 60), 0, 0, 360, 1, -1)  # cut by the right border
    cv2.line(few, (100, 479), (300, 400), 1, 3)  # thin, diagonal, on the bottom border
    calls = []
    stats = cv2.connectedComponentsWithStats
    monkeypatch.setattr(
        cv2, "connectedComponentsWithStats", lambda *a, **k: calls.append(1) or stats(*a, **k)
    )
    paths = set()
    for mask in (noise, ring, few, rng.random((100, 100)) < 0.4):
        for prior in (
            BlobFilter(),
            BlobFilter(min_area=5, min_circularity=0.3, min_fill=0.2),
            BlobFilter(min_area=1, min_aspect=0.5, max_aspect=1.5, max_area=2000),
        ):
            calls.clear()
            got = find_blobs(mask.astype(bool), prior)
            paths.add(len(calls))
            ref = _blobs_one_by_one(mask.astype(bool), prior)
            assert len(got) == len(ref) > 0
            np.testing.assert_array_equal(got.xyxy, ref[:, :4])
            np.testing.assert_array_equal(got.data["area"], ref[:, 4])
            np.testing.assert_allclose(got.data["centroid"], ref[:, 5:7], rtol=0, atol=1e-12)
            np.testing.assert_allclose(got.data["circularity"], ref[:, 7], rtol=1e-12)
    assert paths == {0, 1}  # both ways to the areas ran
