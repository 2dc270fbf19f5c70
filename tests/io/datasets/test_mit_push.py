"""MIT MCube push files: streams, reordered stamps, dead force streams, malformed files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.errors import DatasetFormatError

h5py = pytest.importorskip("h5py")
from robopercept.io.datasets.mit_push import load_mit_pushes, read_mit_push  # noqa: E402


@pytest.fixture(scope="module")
def pushes():
    return load_mit_pushes(need_dataset("mit_push") / "abs_train")


def test_reads_every_push(pushes) -> None:
    assert len(pushes) == 50
    assert {p.shape for p in pushes} == {"rect1", "ellip1", "ellip3", "hex"}
    for p in pushes:
        for a in (p.tip_pose, p.object_pose, p.ft_wrench):
            assert a.shape[1] == 4 and np.all(np.diff(a[:, 0]) > 0)
        assert 0.01 <= p.speed <= 0.1  # m/s from the file name
        dt = np.median(np.diff(p.force_stamps))
        assert 0.003 < dt < 0.005  # ~250 Hz
    # the trap: Vicon stamps step back now and then; sorted, and counted
    assert sum(p.reordered for p in pushes) == 22


def test_dead_force_streams_and_motion_onsets(pushes) -> None:
    dead = [p for p in pushes if np.unique(p.force).size < 20]
    assert len(dead) == 13 and {p.shape for p in dead} == {"rect1"}
    onsets = [p.motion_onset() for p in pushes]
    assert sum(o is None for o in onsets) == 2  # two pushes never move the object 0.5 mm
    for p, o in zip(pushes, onsets, strict=True):
        if o is not None:
            t, d = p.object_displacement()
            assert t[0] <= o <= t[-1] and np.interp(o, t, d) == pytest.approx(5e-4, abs=1e-6)


def test_malformed_files(tmp_path: Path) -> None:
    src = sorted((need_dataset("mit_push") / "abs_train").glob("*.h5"))[0]
    bad = tmp_path / "no_wrench.h5"
    with h5py.File(src) as f, h5py.File(bad, "w") as g:
        g["tip_pose"] = f["tip_pose"][()]
        g["object_pose"] = f["object_pose"][()]
    with pytest.raises(DatasetFormatError, match="missing dataset 'ft_wrench'") as e:
        read_mit_push(bad)
    assert str(bad) in str(e.value)
    wrong = tmp_path / "wrong.h5"
    with h5py.File(wrong, "w") as g:
        for k in ("tip_pose", "object_pose"):
            g[k] = np.c_[np.arange(5.0), np.zeros((5, 3))]
        g["ft_wrench"] = np.zeros((5, 2))
    with pytest.raises(DatasetFormatError, match=r"'ft_wrench' must be \(N >= 2, 4\)"):
        read_mit_push(wrong)
    back = tmp_path / "back.h5"
    with h5py.File(back, "w") as g:
        for k in ("tip_pose", "object_pose", "ft_wrench"):
            g[k] = np.c_[[0.0, 1.0, 0.5, 2.0], np.zeros((4, 3))]
    with pytest.raises(DatasetFormatError, match=r"jumps back by 0\.500 s at row 2"):
        read_mit_push(back)
    txt = tmp_path / "x.h5"
    txt.write_text("not hdf5")
    with pytest.raises(DatasetFormatError, match="not a readable HDF5"):
        read_mit_push(txt)
    (tmp_path / "sub").mkdir()
    with pytest.raises(DatasetFormatError, match=r"no \.h5"):
        load_mit_pushes(tmp_path / "sub")
