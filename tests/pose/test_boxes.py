"""Box ray casting: the compiled slab test equals the numpy path bit for bit (labels and depths),
on rendered towers and on random boxes, axis-aligned ones included (rays parallel to faces)."""

import numpy as np
import pytest

from robopercept.core.jit import use_numba
from robopercept.geometry import SE3, SO3
from robopercept.pose import boxes
from robopercept.pose.tower import BLOCK
from robopercept.sim.datasets.jenga import render_jenga


@pytest.mark.skipif(not use_numba(), reason="numba (robopercept[fast]) not installed")
def test_compiled_cast_equals_the_numpy_path(monkeypatch) -> None:
    rng = np.random.default_rng(0)
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    cases = []
    for seed, i in ((5, 0), (3, 1)):
        s = render_jenga(seed, i)
        cTw = s.world_T_camera.inverse()
        T = np.array([(cTw @ b.world_T_block).as_matrix() for b in s.blocks])
        cases.append((T, np.tile(np.array(BLOCK) / 2, (len(T), 1)), s.camera.K, s.camera.size))
    for k in range(12):
        T = np.stack(
            [
                SE3(
                    SO3.exp(rng.normal(size=3) * (k % 3)),
                    np.r_[rng.normal(size=2) * 0.3, rng.uniform(0.5, 2)],
                ).as_matrix()
                for _ in range(12)
            ]
        )
        if k % 4 == 0:
            T[:, :3, :3] = np.eye(3)  # axis-aligned: rays exactly parallel to faces
        half = rng.uniform(0.02, 0.2, (12, 3))
        half[0, 1] = 0.0  # a box with a zero extent is skipped
        cases.append((T, half, K, (640, 480)))
    roi = (100, 50, 500, 400)
    for T, half, K_, size in cases:
        for r in (None, roi):
            fast = boxes.box_labels(T, half, K_, size, roi=r)
            with monkeypatch.context() as m:
                m.setattr(boxes, "_cast_kernel", lambda: None)
                ref = boxes.box_labels(T, half, K_, size, roi=r)
            assert (ref[0] > 0).sum() > 100
            np.testing.assert_array_equal(fast[0], ref[0])
            np.testing.assert_array_equal(fast[1], ref[1])
