"""Jenga neighbourhoods and the target's .cao model on rendered towers' truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.io.cao import read_cao, write_cao
from robopercept.pose.jenga import face_names, neighbourhood, target_model
from robopercept.sim.datasets.jenga import BLOCK, random_tower


def test_neighbourhoods_of_a_random_tower() -> None:
    blocks = random_tower(np.random.default_rng(4))
    poses = {(b.level, b.slot): b.world_T_block for b in blocks}
    for (lv, sl), T in poses.items():
        nb = neighbourhood(poses, (lv, sl))
        for k in (nb.left, nb.right):
            if k is not None:  # beside it: same level, one block width across (pushes aside)
                d = abs((poses[k].translation - T.translation) @ T.rotation.matrix[:, 1])
                assert k[0] == lv and abs(k[1] - sl) == 1 and 0.023 < d < 0.028
        for k in nb.above + nb.below:  # across it, one level up or down
            dz = poses[k].translation[2] - T.translation[2]
            assert abs(abs(dz) - BLOCK[2]) < 1e-9
            cos = abs(poses[k].rotation.matrix[:, 0] @ T.rotation.matrix[:, 0])
            assert cos < 0.1
        if sl == 1:
            assert (nb.left is not None) == ((lv, 0) in poses)
    with pytest.raises(InvalidInputError, match="no such block"):
        neighbourhood(poses, (99, 0))


def test_target_model_in_the_target_frame(tmp_path: Path) -> None:
    blocks = random_tower(np.random.default_rng(5))
    poses = {(b.level, b.slot): b.world_T_block for b in blocks}
    target = next(k for k in poses if k[1] == 1 and (k[0] + 1, 0) in poses and k[0] > 0)
    m = target_model(poses, target)
    nb = neighbourhood(poses, target)
    assert len(m.points) == 8 * len(nb.blocks()) and len(m.point_faces) == 6 * len(nb.blocks())
    assert np.allclose(m.points[:8].max(0), np.array(BLOCK) / 2)  # the target at the origin
    names = face_names(m)
    assert f"L{target[0]}S1_top" in names and f"L{target[0] + 1}S0_bottom" in names
    # the level above sits on the target's top face
    above = m.points[8 * (1 + (nb.left is not None) + (nb.right is not None)) :][:8]
    assert np.isclose(above[:, 2].min(), BLOCK[2] / 2, atol=1e-9)
    back = read_cao(write_cao(m, tmp_path / "target.cao"))
    assert np.allclose(back.points, m.points, atol=1e-9) and face_names(back) == names


def test_default_target_is_the_first_centre_block_from_the_middle_up() -> None:
    from robopercept.pose.jenga import default_target

    present = {(lv, s) for lv in range(12) for s in range(3)} - {(6, 1)}
    assert default_target(present, 12) == (7, 1)  # (6, 1) is missing
    assert default_target({(0, 0), (7, 2)}, 12) is None
