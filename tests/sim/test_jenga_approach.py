"""Rendered approach sequences: truth consistent with the render, determinism, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.sim.datasets.jenga_approach import approach_sequence


def test_truth_matches_the_rendered_instance_image() -> None:
    seq = approach_sequence(7, frames=5)
    k_target = next(i for i, b in enumerate(seq.blocks) if (b.level, b.slot) == seq.target)
    for k in (0, 4):
        # the centre of the target's end face, seen from the camera, is the target's pixel
        T = seq.camera_T_target(k)
        face = T.act(np.array([[0.0375, 0.0, 0.0], [-0.0375, 0.0, 0.0]]))
        uv, ok = seq.camera.project(face[np.argmin(face[:, 2])][None])
        assert ok.all()
        lab = seq.labels(k)
        u, v = np.round(uv[0]).astype(int)
        assert lab[v, u] == k_target + 1, (k, lab[v - 2 : v + 3, u - 2 : u + 3])
    # the last frame is the pre-push pose: on the block's axis, 12 cm + half a block away
    last = seq.camera_T_target(4)
    assert np.linalg.norm(last.translation[:2]) < 1e-9
    assert last.translation[2] == pytest.approx(0.12 + 0.0375)


def test_frames_are_deterministic_and_occlusion_is_flagged() -> None:
    a = approach_sequence(3, frames=6, occlusion=(2, 3))
    b = approach_sequence(3, frames=6, occlusion=(2, 3))
    np.testing.assert_array_equal(a.image(4), b.image(4))
    assert a.occluded.tolist() == [False, False, True, True, True, False]
    # the plate hides the target in an occluded frame: that frame differs from the same view
    # without the plate around the target's pixel, and only there
    T = a.camera_T_target(3)
    uv, _ = a.camera.project(T.translation[None])
    u, v = np.round(uv[0]).astype(int)
    bare = a.render_at(a.world_T_camera[3], key=3, gain=float(a._gain[3]), blur=float(a._blur[3]))
    diff = np.abs(a.image(3).astype(int) - bare.astype(int)).sum(axis=2)
    assert diff[v - 5 : v + 6, u - 5 : u + 6].min() > 20
    assert np.median(diff[:, :20]) < 5  # the image's left edge is not behind the plate
    assert len(a.model().point_faces) > len(a.model(None).point_faces)


def test_bad_inputs() -> None:
    with pytest.raises(InvalidInputError, match="frames"):
        approach_sequence(0, frames=1)
    with pytest.raises(InvalidInputError, match="occlusion"):
        approach_sequence(0, frames=5, occlusion=(4, 3))
    with pytest.raises(InvalidInputError, match="frame 9"):
        approach_sequence(0, frames=5).image(9)
