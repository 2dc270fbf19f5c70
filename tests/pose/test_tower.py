"""Tower fits on rendered towers with truth: pose, level/slot assignment, missing and pushed blocks.

The fits use the renderer's truth instance masks (the segmenter's own accuracy is tested in
``tests/learn``), on samples of two dataset seeds the fit was not tuned on (seed 0 was used
for development; seeds 5 and 6 here).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3, SO3
from robopercept.pose.boxes import box_labels, undistort_labels
from robopercept.pose.tower import BLOCK, fit_tower, slot_pose
from robopercept.sim.datasets.jenga import JengaSample, render_jenga

pytestmark = pytest.mark.xdist_group("tower")

_SAMPLES = [(5, i) for i in range(5)] + [(6, i) for i in range(5)]


@dataclass
class _Eval:
    pose_ok: bool
    rot_deg: float
    trans_mm: float
    assigned: int
    visible: int
    missing_true: int
    missing_found: int
    missing_false: int
    pushes: list[tuple[float, float | None]]  # (truth, estimate) m


def _evaluate(s: JengaSample) -> _Eval:
    fit = fit_tower(s.instance, s.camera)
    cTw = s.world_T_camera.inverse()
    # the bare tower's 180-degree symmetry: compare with the nearer of the two frames
    errs = []
    for flip in (0, 1):
        T = fit.camera_T_tower @ SE3(SO3.exp([0.0, 0.0, np.pi * flip]), np.zeros(3))
        e = T.inverse() @ cTw
        errs.append((float(np.linalg.norm(e.rotation.log())), flip, e))
    rot, flip, e = min(errs, key=lambda c: c[0])

    def key(level: int, slot: int) -> tuple[int, int]:
        return (level, 2 - slot if flip else slot)

    asg = fit.assignment()
    vis = [k for k in range(len(s.blocks)) if np.count_nonzero(s.instance == k + 1) >= 40]
    ok = sum(asg.get(k + 1) == key(s.blocks[k].level, s.blocks[k].slot) for k in vis)
    present = {(b.level, b.slot) for b in s.blocks}
    n = max(b.level for b in s.blocks) + 1
    # truth: the missing slots that a block there would show >= 40 px of (the others are hidden)
    T = [(cTw @ b.world_T_block).as_matrix() for b in s.blocks]
    truth_missing = set()
    for k in {(lv, sl) for lv in range(n) for sl in range(3)} - present:
        lab, _ = box_labels(
            np.array([*T, (cTw @ slot_pose(*k)).as_matrix()]),
            np.tile(np.array(BLOCK) / 2, (len(T) + 1, 1)),
            s.camera.K,
            s.camera.size,
        )
        if np.count_nonzero(lab == len(T) + 1) >= 40:
            truth_missing.add(key(*k))
    est_missing = {(x.level, x.slot) for x in fit.slots if x.state == "missing"}
    hidden = {
        key(*k) for k in {(lv, sl) for lv in range(n) for sl in range(3)} - present
    } - truth_missing
    pushes = []
    for b in s.blocks:
        if b.push != 0 and b.level < fit.levels:
            st = fit.slot(*key(b.level, b.slot))
            est = None if st.push_m is None else (-st.push_m if flip else st.push_m)
            pushes.append((b.push, est))
    return _Eval(
        rot < np.deg2rad(3) and np.linalg.norm(e.translation) < 0.01,
        float(np.rad2deg(rot)),
        float(1000 * np.linalg.norm(e.translation)),
        ok,
        len(vis),
        len(truth_missing),
        len(truth_missing & est_missing),
        len(est_missing - truth_missing - hidden),
        pushes,
    )


@pytest.fixture(scope="module")
def evals() -> list[_Eval]:
    return [_evaluate(render_jenga(seed, i)) for seed, i in _SAMPLES]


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


def test_tower_pose_and_assignment(evals: list[_Eval]) -> None:
    ok = [e for e in evals if e.pose_ok]
    rot = np.median([e.rot_deg for e in ok])
    tr = np.median([e.trans_mm for e in ok])
    acc = sum(e.assigned for e in ok) / sum(e.visible for e in ok)
    print(f"pose ok {len(ok)}/{len(evals)}; {rot:.2f} deg, {tr:.1f} mm median; assigned {acc:.3f}")
    assert len(ok) >= 8  # of 10 (measured: 9)
    assert rot <= 0.6 and tr <= 1.5  # measured 0.21 deg, 0.5 mm
    assert acc >= 0.98  # measured 1.000


def test_missing_and_pushed_blocks(evals: list[_Eval]) -> None:
    ok = [e for e in evals if e.pose_ok]
    recall = sum(e.missing_found for e in ok) / max(1, sum(e.missing_true for e in ok))
    false = sum(e.missing_false for e in ok)
    pushes = [p for e in ok for p in e.pushes]
    got = [(t, v) for t, v in pushes if v is not None]
    err = np.abs([1000 * (t - v) for t, v in got])
    print(
        f"missing recall {recall:.2f}, {false} false; pushes reported {len(got)}/{len(pushes)}, "
        f"error median {np.median(err):.1f} mm, p90 {np.percentile(err, 90):.1f} mm"
    )
    assert recall >= 0.9  # measured 1.00
    assert false <= sum(e.missing_true for e in ok)  # measured 4
    assert len(got) >= 0.7 * len(pushes)  # measured 29 / 34
    assert np.median(err) <= 1.5 and np.percentile(err, 90) <= 3.0  # measured 0.7 / 1.8 mm


@pytest.mark.xfail(strict=True, reason="issue 16: level/slot >= 99 %, missing recall >= 0.95")
def test_acceptance_assignment_99_percent(evals: list[_Eval]) -> None:
    acc = sum(e.assigned for e in evals) / sum(e.visible for e in evals)
    recall = sum(e.missing_found for e in evals) / max(1, sum(e.missing_true for e in evals))
    assert acc >= 0.99 and recall >= 0.95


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
