"""Tower fits on rendered towers with truth: pose, level/slot assignment, missing and pushed blocks.

The fits use the renderer's truth instance masks (the segmenter's own accuracy is tested in
``tests/learn``), on two images of each of five dataset seeds the fit was not tuned on (seed 0
was used for development; seeds 5-9 here; docs/accuracy.md has all five images of each).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.eval.tower import TowerScore, score_tower
from robopercept.pose.boxes import box_labels, undistort_labels
from robopercept.pose.tower import BLOCK, TowerFit, fit_tower, slot_pose
from robopercept.sim.datasets.jenga import render_jenga

pytestmark = pytest.mark.xdist_group("tower")

_SAMPLES = [(seed, i) for seed in (5, 6, 7, 8, 9) for i in (0, 1)]


@pytest.fixture(scope="module")
def fits() -> list[tuple[object, TowerFit, TowerScore]]:
    out = []
    for seed, i in _SAMPLES:
        s = render_jenga(seed, i)
        f = fit_tower(s.instance, s.camera)
        out.append((s, f, score_tower(f, s)))
    return out


@pytest.fixture(scope="module")
def evals(fits) -> list[TowerScore]:
    return [e for _, _, e in fits]


def test_box_labels_are_the_renderers_instance_image() -> None:
    s = render_jenga(5, 0)
    cTw = s.world_T_camera.inverse()
    T = np.array([(cTw @ b.world_T_block).as_matrix() for b in s.blocks])
    lab, depth = box_labels(T, np.tile(np.array(BLOCK) / 2, (len(T), 1)), s.camera.K, s.camera.size)
    obs = undistort_labels(s.instance, s.camera)
    edge = cv2.dilate(
        (cv2.Laplacian(obs.astype(np.float32), cv2.CV_32F) != 0).astype(np.uint8), np.ones((3, 3))
    )
    fg = (obs > 0) | (lab > 0)
    inner = fg & (edge == 0)
    # the renderer samples the supersampled z-buffer; only pixels on an outline may differ
    assert inner.sum() > 3000 and np.all(obs[inner] == lab[inner])
    assert np.isfinite(depth[lab > 0]).all() and np.isinf(depth[lab == 0]).all()


def test_slot_poses_are_the_simulators() -> None:
    s = render_jenga(5, 1)
    for b in s.blocks:
        T = slot_pose(b.level, b.slot, b.push)
        assert np.linalg.norm(T.translation - b.world_T_block.translation) < 0.004  # jitter
        cos = T.rotation.matrix[:, 0] @ b.world_T_block.rotation.matrix[:, 0]
        assert cos > np.cos(np.deg2rad(2))


def test_tower_pose_and_assignment(evals: list[TowerScore]) -> None:
    ok = [e for e in evals if e.pose_ok]
    rot = np.median([e.rot_deg for e in ok])
    tr = np.median([e.trans_mm for e in ok])
    acc = sum(e.assigned for e in ok) / sum(e.visible for e in ok)
    print(f"pose ok {len(ok)}/{len(evals)}; {rot:.2f} deg, {tr:.1f} mm median; assigned {acc:.3f}")
    assert len(ok) >= 8  # of 10 (measured: 9; seed 5 image 1 does not show its base)
    assert rot <= 0.6 and tr <= 1.5  # measured 0.36 deg, 0.7 mm
    assert acc >= 0.98  # measured 0.996


def test_missing_and_pushed_blocks(evals: list[TowerScore]) -> None:
    ok = [e for e in evals if e.pose_ok]
    recall = sum(e.missing_found for e in ok) / max(1, sum(e.missing_findable for e in ok))
    false = sum(e.missing_false for e in ok)
    pushes = [p for e in ok for p in e.pushes]
    got = [(t, v) for t, v in pushes if v is not None]
    err = np.abs([1000 * (t - v) for t, v in got])
    print(
        f"missing recall {recall:.2f}, {false} false; pushes reported {len(got)}/{len(pushes)}, "
        f"error median {np.median(err):.1f} mm, p90 {np.percentile(err, 90):.1f} mm"
    )
    assert recall >= 0.9  # measured 1.00 (13 findable)
    assert false <= sum(e.missing_findable for e in ok)  # measured 3
    assert len(got) >= 0.7 * len(pushes)  # measured 25 / 28 (of those showing >= 40 px)
    assert np.median(err) <= 1.5 and np.percentile(err, 90) <= 3.0  # measured 0.6 / 1.5 mm


def test_assignment_on_ok_fits_and_no_silent_wrong_numbering(fits) -> None:
    """Level/slot assignment on the fits that report ok, and no wrong level count reported ok.

    A fit whose image does not show the tower's base (seed 5 image 1: the bottom two levels
    are below the frame) cannot count the levels; it must say so (questionable,
    ``base_visible`` False) rather than number them wrongly as ok, and told the level count
    (``levels=``, as a user who knows the tower passes) it assigns its blocks.

    Measured on two machines: 9 fits ok, 274 of 275 blocks assigned (the issue's >= 99 %) on
    one; on the other (2026-12-25) 8 ok, 240 of 243 (0.988; seed 8 image 0 16 of 19 at 1.9 deg)
    and seed 9 image 0 wrong by two levels (reported questionable, base visible; told the count
    still 4 of 32): the same code and renders, last-bit numerical differences (the GL and numpy
    rasterisers' masks differ by 0-9 pixels, and one pixel flips seed 9 image 0). The bounds
    here hold on both; the issue's 99 % is not robustly met (issue 16).
    """
    for _, f, e in fits:  # no silent wrong numbering
        if not e.levels_ok:
            assert f.status is Status.QUESTIONABLE
    ok = [e for _, f, e in fits if f.status is Status.OK]
    acc = sum(e.assigned for e in ok) / sum(e.visible for e in ok)
    recall = sum(e.missing_found for e in ok) / max(1, sum(e.missing_findable for e in ok))
    assert len(ok) >= 8 and acc >= 0.98 and recall >= 0.95, (len(ok), acc, recall)
    told = [
        score_tower(fit_tower(s.instance, s.camera, levels=max(b.level for b in s.blocks) + 1), s)
        for s, f, _ in fits
        if not f.base_visible
    ]
    assert len(told) >= 1 and all(
        f.status is not Status.OK for _, f, _ in fits if not f.base_visible
    )
    acc = sum(e.assigned for e in told) / sum(e.visible for e in told)
    print(f"ok fits {len(ok)}, told the levels {len(told)}: assigned {acc:.3f}")
    assert acc >= 0.99


@pytest.mark.xfail(
    strict=True,
    reason="issue 16: pushed blocks found (displacement measured) >= 0.95: 25 of the 28 that "
    "show (two 5-6 mm pushes on far towers are not seen, one is put on its neighbour's slot)",
)
def test_acceptance_pushed_blocks_found_within_3_mm(evals: list[TowerScore]) -> None:
    ok = [e for e in evals if e.pose_ok]
    pushes = [p for e in ok for p in e.pushes]
    got = [abs(t - v) for t, v in pushes if v is not None]
    assert len(got) >= 0.95 * len(pushes) and max(got) <= 0.003


def test_base_and_top_visibility(fits) -> None:
    """The base/top checks: set where the image shows the tower ending, cleared where the
    tower runs out of the frame (seed 5 image 1)."""
    flags = {
        k: (f.base_visible, f.top_visible) for k, (_, f, _) in zip(_SAMPLES, fits, strict=True)
    }
    assert flags.pop((5, 1)) == (False, True)
    assert all(flags.values()), flags


def test_bad_inputs() -> None:
    s = render_jenga(5, 0)
    with pytest.raises(InvalidInputError, match="integer instance image"):
        fit_tower(s.instance.astype(np.float32), s.camera)
    with pytest.raises(InvalidInputError, match="but the camera is"):
        fit_tower(s.instance[:100], s.camera)
    with pytest.raises(InvalidInputError, match="no tower to fit"):
        fit_tower(np.zeros_like(s.instance), s.camera)
    with pytest.raises(InvalidInputError, match="negative"):
        fit_tower(s.instance - 5, s.camera)
