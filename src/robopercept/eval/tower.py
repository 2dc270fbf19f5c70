"""A tower fit scored against a rendered tower's truth: pose, level/slot assignment, missing and
pushed blocks.

The truth is anything with the attributes of :class:`robopercept.sim.datasets.jenga.JengaSample`
(``blocks`` with ``level``, ``slot``, ``push``; ``instance`` (block ``k`` is label ``k + 1``);
``camera``; ``world_T_camera``; the world frame is the tower frame). A bare tower looks the same
turned by 180 degrees, so the fit is compared with the nearer of the truth's two frames (slot
``s`` <-> ``2 - s``, push sign flipped).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robopercept.geometry import SE3, SO3
from robopercept.pose.boxes import box_labels
from robopercept.pose.tower import BLOCK, TowerFit, slot_pose

__all__ = ["TowerScore", "match_masks", "score_tower"]


@dataclass
class TowerScore:
    """Scores of one fit (see :func:`score_tower`).

    ``rot_deg``/``trans_mm``: error of the camera in the tower frame; ``pose_ok`` within 3 deg
    and 10 mm; ``visible``: truth blocks showing >= ``min_px``; ``assigned``: of those, the
    ones whose mask got their true (level, slot); ``missing_findable``: truth-missing slots a
    block would show >= ``min_px`` in; ``missing_found`` of them reported missing;
    ``missing_false``: reported missing where a block is; ``pushes``: (truth, estimate or None)
    m of every pushed block the fit has a slot for and that shows >= ``min_px``.
    """

    rot_deg: float
    trans_mm: float
    pose_ok: bool
    levels_ok: bool
    visible: int
    assigned: int
    missing_findable: int
    missing_found: int
    missing_false: int
    pushes: list[tuple[float, float | None]] = field(default_factory=list)


def match_masks(labels: np.ndarray, instance: np.ndarray, min_iou: float = 0.5) -> dict[int, int]:
    """Predicted mask label -> truth instance label, one to one, by IoU >= ``min_iou``."""
    from scipy.optimize import linear_sum_assignment

    a, b = labels.ravel().astype(np.int64), instance.ravel().astype(np.int64)
    na, nb = int(a.max()) + 1, int(b.max()) + 1
    full = np.bincount(a * nb + b, minlength=na * nb).reshape(na, nb).astype(np.float64)
    C = full[1:, 1:]
    if C.size == 0:
        return {}
    iou = C / np.maximum(full[1:].sum(1)[:, None] + full[:, 1:].sum(0)[None] - C, 1)
    r, c = linear_sum_assignment(-iou)
    return {int(i + 1): int(j + 1) for i, j in zip(r, c, strict=True) if iou[i, j] >= min_iou}


def score_tower(
    fit: TowerFit, truth: Any, mask_to_truth: dict[int, int] | None = None, min_px: int = 40
) -> TowerScore:
    """Score ``fit`` against ``truth`` (a rendered tower's sample).

    ``mask_to_truth`` maps the fit's mask labels to truth instance labels (identity when the
    fit ran on the truth's own instance image; :func:`match_masks` for a segmenter's).
    """
    cTw = truth.world_T_camera.inverse()
    errs = []
    for flip in (0, 1):
        T = fit.camera_T_tower @ SE3(SO3.exp([0.0, 0.0, np.pi * flip]), np.zeros(3))
        e = T.inverse() @ cTw
        errs.append((float(np.linalg.norm(e.rotation.log())), flip, e))
    rot, flip, e = min(errs, key=lambda c: c[0])

    def key(level: int, slot: int) -> tuple[int, int]:
        return (level, 2 - slot if flip else slot)

    blocks = truth.blocks
    n = max(b.level for b in blocks) + 1
    to_truth = mask_to_truth
    asg = {(to_truth.get(m) if to_truth is not None else m): k for m, k in fit.assignment().items()}
    vis = [k for k in range(len(blocks)) if np.count_nonzero(truth.instance == k + 1) >= min_px]
    ok = sum(asg.get(k + 1) == key(blocks[k].level, blocks[k].slot) for k in vis)
    present = {(b.level, b.slot) for b in blocks}
    T = [(cTw @ b.world_T_block).as_matrix() for b in blocks]
    findable, hidden = set(), set()
    for k in {(lv, sl) for lv in range(n) for sl in range(3)} - present:
        lab, _ = box_labels(
            np.array([*T, (cTw @ slot_pose(*k)).as_matrix()]),
            np.tile(np.array(BLOCK) / 2, (len(T) + 1, 1)),
            truth.camera.K,
            truth.camera.size,
        )
        (findable if np.count_nonzero(lab == len(T) + 1) >= min_px else hidden).add(key(*k))
    reported = {(x.level, x.slot) for x in fit.slots if x.state == "missing"}
    pushes = []
    got = {(x.level, x.slot): x for x in fit.slots}
    for k, b in enumerate(blocks):
        x = got.get(key(b.level, b.slot))
        # a block pushed out of sight (to the far side) cannot be measured: like a missing
        # block, a push counts only where the block shows >= min_px
        if b.push != 0 and x is not None and k in vis:
            est = None if x.push_m is None else (-x.push_m if flip else x.push_m)
            pushes.append((float(b.push), est))
    return TowerScore(
        float(np.rad2deg(rot)),
        float(1000 * np.linalg.norm(e.translation)),
        bool(rot < np.deg2rad(3) and np.linalg.norm(e.translation) < 0.01),
        fit.levels == n,
        len(vis),
        int(ok),
        len(findable),
        len(findable & reported),
        len(reported - findable - hidden),
        pushes,
    )
