import numpy as np
import pytest

from robopercept.calib import default_camera, detect_board
from robopercept.camera import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3, SO3
from robopercept.sim.render import Material, Scene, render, scene_from_world
from robopercept.sim.world import Surface, Target, World, load_scenario

# optical frame looking along world +x: x right = world -y, y down = world -z, z forward = world +x
LOOK_X = SO3(np.column_stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]]).astype(float))


def _board_world(tilt=0.3):
    board = Target(
        "chessboard",
        SE3(
            SO3.from_rpy(0.0, 0.0, np.pi + tilt)
            @ SO3(np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])),
            [0.0, 0.0, 1.3],
        ),
        np.array([0.6, 0.45]),
        Surface(np.array([255.0, 255.0, 255.0]), "checker"),
        board=(9, 6),
        square=0.05,
    )
    return World("board", targets=[board], ceiling_height=3.0)


@pytest.mark.parametrize(
    "cam",
    [
        default_camera(),
        PinholeCamera([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]], np.zeros(5), (640, 480)),
    ],
)
@pytest.mark.parametrize("backend", ["numpy", "auto"])
def test_rendered_chessboard_corners_match_projection(cam, backend):
    world = _board_world()
    t = world.targets[0]
    T = SE3(SO3.from_rpy(0.0, 0.05, 0.0) @ LOOK_X, [-0.75, 0.05, 1.3])
    res = render(scene_from_world(world), cam, T, supersample=3, backend=backend)
    gray = res.image[..., 1]
    det = detect_board(gray, (9, 6))
    assert det.found, det.reason
    truth, valid = cam.project(T.inverse().act(t.board_points_world()))
    assert valid.all()
    err = np.linalg.norm(det.corners - truth, axis=1)
    if np.linalg.norm(det.corners[0] - truth[-1]) < np.linalg.norm(det.corners[0] - truth[0]):
        err = np.linalg.norm(
            det.corners[::-1] - truth, axis=1
        )  # OpenCV may report the reverse order
    print(f"max corner error {err.max():.3f} px, rms {np.sqrt(np.mean(err**2)):.3f} px")
    assert err.max() < 0.5, err.max()


def test_instance_masks_and_depth():
    world = _board_world(tilt=0.0)
    cam = PinholeCamera([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]], np.zeros(5), (640, 480))
    T = SE3(LOOK_X, [-1.0, 0.0, 1.3])
    res = render(scene_from_world(world), cam, T)
    ids = {v: k for k, v in res.labels.items()}
    m = res.mask(ids["chessboard:0"])
    # the 0.6 x 0.45 m board at 1 m: 300 x 225 px
    rows, cols = np.nonzero(m)
    assert (
        abs((cols.max() - cols.min() + 1) - 300) <= 1
        and abs((rows.max() - rows.min() + 1) - 225) <= 1
    )
    np.testing.assert_allclose(res.depth[m], 1.0, atol=1e-9)
    assert res.image.dtype == np.uint8 and res.image.shape == (480, 640, 3)


def test_cuboid_stack_and_facade():
    sc = Scene()
    mat = sc.material(Material((200.0, 170.0, 120.0), "wood", 0.1))
    for k in range(3):
        sc.add_cuboid(
            SE3(SO3.exp([0, 0, 0.4 * k]), [1.0, 0.0, 0.0075 + 0.015 * k]),
            (0.075, 0.025, 0.015),
            mat,
            sc.instance(f"block:{k}"),
        )
    cam = PinholeCamera([[800.0, 0, 319.5], [0, 800.0, 239.5], [0, 0, 1]], np.zeros(5), (640, 480))
    T = SE3(SO3.from_rpy(0.0, 0.5, 0.0) @ LOOK_X, [0.7, 0.0, 0.2])
    res = render(sc, cam, T)
    assert set(np.unique(res.instance)) >= {1, 2, 3}
    facade = load_scenario("facade")
    res = render(scene_from_world(facade), default_camera(), SE3(LOOK_X, [2.0, 0.0, 2.5]))
    labels = set(res.labels[i] for i in np.unique(res.instance) if i)
    assert sum(lbl.startswith("window:") for lbl in labels) >= 5 and any(
        lbl.startswith("person") for lbl in labels
    )


def test_moderngl_and_numpy_masks_agree():
    from robopercept.sim.render import gl_available
    from robopercept.sim.render_gl import _STATE

    if not gl_available():
        pytest.skip(
            f"moderngl/EGL unavailable ({_STATE.get('error', 'moderngl not installed')}); pip install 'robopercept[render]'"
        )
    facade = load_scenario("facade")
    scene = scene_from_world(facade)
    for cam, T in [
        (default_camera(), SE3(SO3.from_rpy(0.03, -0.05, 0.2) @ LOOK_X, [2.5, -1.0, 2.2])),
        (
            PinholeCamera(
                [[700.0, 0, 319.5], [0, 700.0, 239.5], [0, 0, 1]], np.zeros(5), (640, 480)
            ),
            SE3(LOOK_X, [4.0, 2.0, 1.5]),
        ),
    ]:
        a = render(scene, cam, T, backend="numpy")
        b = render(scene, cam, T, backend="moderngl")
        for i in np.unique(a.instance[a.instance > 0]):
            ma, mb = a.instance == i, b.instance == i
            iou = (ma & mb).sum() / (ma | mb).sum()
            assert iou > 0.99, (a.labels[int(i)], iou)
        both = np.isfinite(a.depth) & np.isfinite(b.depth) & (a.instance == b.instance)
        assert np.abs(a.depth[both] - b.depth[both]).max() < 1e-3
        assert np.abs(a.image.astype(int) - b.image.astype(int)).mean() < 2.0
    with pytest.raises(InvalidInputError, match="backend"):
        render(scene, default_camera(), SE3(LOOK_X, [2.0, 0.0, 2.0]), backend="vulkan")
