import numpy as np

from robopercept.calib import default_camera, render_board_views


def test_deterministic_and_in_image():
    a = render_board_views(3, seed=7)
    b = render_board_views(3, seed=7)
    assert all(np.array_equal(x, y) for x, y in zip(a.images, b.images, strict=True))
    assert not np.array_equal(a.images[0], render_board_views(1, seed=8).images[0])
    cam = default_camera()
    for c in a.corners:
        assert c.shape == (54, 2)
        assert cam.in_image(c).all()


def test_rendered_corner_is_a_checker_corner():
    v = render_board_views(1, seed=1, noise_std=0.0)
    img = v.images[0].astype(float)
    u, w = np.rint(v.corners[0][20]).astype(int)
    patch = img[w - 3 : w + 4, u - 3 : u + 4]
    # a chessboard corner: diagonally opposite quadrants match, neighbouring ones differ
    q = [patch[:3, :3].mean(), patch[:3, 4:].mean(), patch[4:, 4:].mean(), patch[4:, :3].mean()]
    assert abs(q[0] - q[2]) < 40 and abs(q[1] - q[3]) < 40
    assert abs(q[0] - q[1]) > 50
