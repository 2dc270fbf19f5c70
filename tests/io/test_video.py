"""open_source: every kind of image source, photos of different sizes, unreadable files named."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from robopercept.errors import InvalidInputError
from robopercept.io.video import ImageSource, natural_key, open_source


def _img(w: int, h: int, v: int) -> np.ndarray:
    im = np.zeros((h, w, 3), np.uint8)
    im[:] = v
    return im


def test_folder_of_photos_each_at_its_own_size(tmp_path) -> None:
    sizes = [(64, 48), (120, 90), (33, 77), (640, 480)]
    for k, (w, h) in enumerate(sizes):
        cv2.imwrite(str(tmp_path / f"img{k * 5}.png"), _img(w, h, 10 * k))
    (tmp_path / "img7.jpg").write_bytes(b"not a jpeg")
    (tmp_path / "notes.txt").write_text("ignored: not an image extension")
    src = open_source(tmp_path)
    frames = list(src)
    assert [f.frame_id for f in frames] == ["img0.png", "img5.png", "img10.png", "img15.png"]
    assert [f.size for f in frames] == sizes
    assert src.bad == [("img7.jpg", "not a decodable image (or larger than OpenCV's pixel limit)")]
    assert [f.index for f in frames] == [1, 2, 4, 5]  # position among the files, bad one included
    assert src.kind == "folder" and src.n_frames == 5
    assert list(src) and src.bad_frames == 1  # iterating again restarts the count


def test_non_utf8_name_fifo_and_sixteen_bit(tmp_path) -> None:
    odd = os.path.join(os.fsencode(tmp_path), b"caf\xe9.png")
    _, buf = cv2.imencode(".png", _img(20, 10, 7))
    with open(odd, "wb") as fh:
        fh.write(buf.tobytes())
    os.mkfifo(tmp_path / "pipe.png")  # would block a plain open(); refused instead
    cv2.imwrite(str(tmp_path / "deep.png"), np.full((8, 8), 65535, np.uint16))
    src = open_source(tmp_path)
    frames = list(src)
    assert sorted(f.size for f in frames) == [(8, 8), (20, 10)]
    assert frames[[f.size for f in frames].index((8, 8))].image.max() == 255
    assert src.bad == [("pipe.png", "not a regular file")]


def test_glob_single_image_video_and_mot_folder(tmp_path) -> None:
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"a{k}.png"), _img(32, 24, k))
    g = open_source(str(tmp_path / "a*.png"))
    assert g.kind == "glob" and [f.frame_id for f in g] == ["a0.png", "a1.png", "a2.png"]
    one = open_source(tmp_path / "a1.png")
    assert [f.frame_id for f in one] == ["a1.png"]
    vid = tmp_path / "v.avi"
    wr = cv2.VideoWriter(str(vid), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (32, 24))
    for k in range(5):
        wr.write(_img(32, 24, 40 * k))
    wr.release()
    v = open_source(vid)
    fr = list(v)
    assert v.kind == "video" and len(fr) == 5 and fr[0].frame_id == "frame_000001"
    assert v.size == (32, 24) and abs(fr[1].stamp - 0.1) < 1e-9 and not v.bad
    seq = tmp_path / "SEQ-01"
    (seq / "img1").mkdir(parents=True)
    (seq / "gt").mkdir()
    for k in range(1, 4):
        cv2.imwrite(str(seq / "img1" / f"{k:06d}.jpg"), _img(40, 30, k))
    (seq / "seqinfo.ini").write_text(
        "[Sequence]\nname=SEQ-01\nframeRate=5\nseqLength=3\nimWidth=40\nimHeight=30\n"
    )
    (seq / "gt" / "gt.txt").write_text("1,1,1,1,10,10,1,1,1\n2,1,2,1,10,10,1,1,1\n")
    m = open_source(seq)
    assert m.kind == "mot" and m.name == "SEQ-01" and m.frame_rate == 5 and m.size == (40, 30)
    assert len(m.gt.frame) == 2 and [f.index for f in m] == [1, 2, 3]


def test_errors_name_the_source(tmp_path) -> None:
    with pytest.raises(InvalidInputError, match="no such file"):
        open_source(tmp_path / "missing")
    with pytest.raises(InvalidInputError, match="matches no image"):
        open_source(str(tmp_path / "*.png"))
    with pytest.raises(InvalidInputError, match="no images found"):
        open_source(tmp_path)
    (tmp_path / "x.mp4").write_bytes(b"\x00" * 100)
    with pytest.raises(InvalidInputError, match="cannot open"):
        open_source(tmp_path / "x.mp4")
    with pytest.raises(InvalidInputError, match="expected a path"):
        open_source(3.5)  # type: ignore[arg-type]
    # a topic names a bag's image stream: for anything else it is refused, not ignored
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((8, 8), np.uint8))
    for src in (tmp_path, tmp_path / "a.png", str(tmp_path / "*.png"), 0, "0"):
        with pytest.raises(InvalidInputError, match=r"'/camera/image_raw'.*not a ROS bag"):
            open_source(src, topic="/camera/image_raw")


def test_in_memory_frames_and_natural_order() -> None:
    from robopercept.types import Frame

    src = ImageSource.from_frames("mem", lambda: (Frame(_img(8, 8, k)) for k in range(3)), 3, 10.0)
    assert len(list(src)) == 3 and open_source(src) is src
    assert sorted(["f10", "f2", "F1"], key=natural_key) == ["F1", "f2", "f10"]


def test_truncated_and_oversized_images_are_named_not_decoded(tmp_path) -> None:
    """Reliability D8, D12: a truncated JPEG/PNG and a PNG whose header claims 10^10 pixels are
    skipped with their reason; the good frame still comes through."""

    cv2.imwrite(str(tmp_path / "a_good.png"), _img(40, 30, 9))
    _, jpg = cv2.imencode(".jpg", _img(64, 48, 100))
    (tmp_path / "b_cut.jpg").write_bytes(jpg.tobytes()[: len(jpg) // 2])
    _, png = cv2.imencode(".png", np.random.default_rng(0).integers(0, 255, (48, 64, 3), np.uint8))
    (tmp_path / "c_cut.png").write_bytes(png.tobytes()[: len(png) // 2])

    from robopercept.testing.files import png_bomb

    (tmp_path / "d_bomb.png").write_bytes(png_bomb())
    src = open_source(tmp_path)
    assert [f.frame_id for f in src] == ["a_good.png"]
    why = dict(src.bad)
    assert "truncated JPEG" in why["b_cut.jpg"] and "truncated PNG" in why["c_cut.png"]
    assert why["d_bomb.png"].startswith(("not decodable", "not a decodable"))


def test_a_truncated_video_counts_its_missing_frames(tmp_path) -> None:
    """Reliability D11: a 30-frame video cut in half reads its first frames and names the
    rest as undecodable instead of reporting success."""
    vid = tmp_path / "v.avi"
    wr = cv2.VideoWriter(str(vid), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for k in range(30):
        wr.write(_img(64, 48, 8 * k))
    wr.release()
    data = vid.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    src = open_source(cut)
    good = list(src)
    assert 0 < len(good) < 30 and len(good) + src.bad_frames == 30
    assert all(why == "undecodable video frame" for _, why in src.bad)


def test_png_chunk_longer_than_the_file_is_refused_before_decoding(tmp_path):
    """Found by fuzzing: a 130-byte PNG whose last chunk claimed 4 GB made OpenCV allocate
    4.2 GB and take 13 s; the chunk lengths are checked against the file first."""
    import cv2

    from robopercept.io.video import read_image

    ok = cv2.imencode(".png", np.zeros((6, 8, 3), np.uint8))[1].tobytes()
    bad = bytearray(ok)
    iend = bad.rindex(b"IEND") - 4
    bad[iend : iend + 4] = (0xFFFF0000).to_bytes(4, "big")
    (tmp_path / "bomb.png").write_bytes(bytes(bad))
    img, why = read_image(tmp_path / "bomb.png")
    assert img is None and "corrupt PNG (chunk b'IEND'" in why and "claims 4294901760" in why
    (tmp_path / "ok.png").write_bytes(ok)
    assert read_image(tmp_path / "ok.png")[0].shape == (6, 8, 3)
