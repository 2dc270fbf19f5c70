"""Inputs shared by the probe replay: small copies of the real datasets and one simulated run,
built once per worker (the replay changes copies, never ``$ROBOPERCEPT_DATA``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from tests.conftest import need_dataset
from tests.probe._harness import Probe, copy_tree

from robopercept.cli.main import main
from robopercept.testing.files import png_bomb  # noqa: F401 - used by the probe modules


@pytest.fixture
def probe(tmp_path: Path) -> Probe:
    return Probe(tmp_path)


@pytest.fixture(scope="session")
def board_dir() -> Path:
    """The 13 real OpenCV chessboard views (9x6 inner corners)."""
    return need_dataset("opencv_chessboard")


@pytest.fixture(scope="session")
def mot_seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """PETS09-S2L1 cut to its first 12 frames (MOTChallenge layout, det and gt)."""
    src = need_dataset("mot_sequences") / "PETS09-S2L1"
    dst = tmp_path_factory.mktemp("mot") / "PETS09-S2L1"
    (dst / "img1").mkdir(parents=True)
    (dst / "det").mkdir()
    (dst / "gt").mkdir()
    for i in range(1, 13):
        (dst / "img1" / f"{i:06d}.jpg").write_bytes((src / "img1" / f"{i:06d}.jpg").read_bytes())
    for sub in ("det/det.txt", "gt/gt.txt"):
        rows = (src / sub).read_text().splitlines()
        (dst / sub).write_text("\n".join(r for r in rows if int(r.split(",")[0]) <= 12) + "\n")
    ini = (src / "seqinfo.ini").read_text().replace("seqLength=120", "seqLength=12")
    (dst / "seqinfo.ini").write_text(ini)
    return dst


def fresh_mot(mot_seq: Path, tmp: Path) -> Path:
    """A writable copy of the 12-frame sequence for a case to damage."""
    return copy_tree(mot_seq, tmp / "seq")


@pytest.fixture(scope="session")
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulated office run (30 steps) with panoramas every 5 steps, as `sim` writes it."""
    out = tmp_path_factory.mktemp("sim") / "run"
    assert (
        main(
            [
                "sim",
                "--steps",
                "30",
                "--image-every",
                "5",
                "--no-pinhole",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    return out


@pytest.fixture(scope="session")
def mrclam1() -> Path:
    return need_dataset("mrclam") / "MRCLAM_Dataset1"
