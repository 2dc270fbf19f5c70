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


def _require_gl():
    from robopercept.sim.render import gl_available
    from robopercept.sim.render_gl import _STATE

    if not gl_available():
        pytest.skip(
            f"moderngl/EGL unavailable ({_STATE.get('error', 'moderngl not installed')}); pip install 'robopercept[render]'"
        )


def _agreement(a, b):
    """min IoU over instances >= 100 px, fraction of pixels with another instance, relative
    depth error (99.9th percentile, same instance), fraction of pixels > 1 grey level apart and
    the mean colour difference."""
    ious = []
    for i in np.unique(np.r_[a.instance.ravel(), b.instance.ravel()]):
        ma, mb = a.instance == i, b.instance == i
        if i and ma.sum() >= 100:
            ious.append((ma & mb).sum() / (ma | mb).sum())
    same = (a.instance == b.instance) & np.isfinite(a.depth)
    assert np.array_equal(np.isfinite(a.depth[same]), np.isfinite(b.depth[same]))
    rel = np.abs(a.depth[same] - b.depth[same]) / a.depth[same]
    d = np.abs(a.image.astype(int) - b.image.astype(int)).max(2)
    return (
        min(ious),
        (a.instance != b.instance).mean(),
        np.quantile(rel, 0.999),
        (d > 1).mean(),
        d.mean(),
    )


def _world_views():
    rng = np.random.default_rng(11)
    wide = PinholeCamera(
        [[450.0, 0, 319.5], [0, 450.0, 239.5], [0, 0, 1]], [-0.05, 0.01, 0, 0, 0], (640, 480)
    )
    for name, lo, hi in (
        ("office", (1, 1), (19, 14)),
        ("store", (1, 1), (11, 9)),
        ("facade", (-1, -4), (5, 4)),
    ):
        world = load_scenario(name)
        for k in range(3):
            xy = rng.uniform(lo, hi)
            yaw = rng.uniform(-0.6, 0.6) if name == "facade" else rng.uniform(-np.pi, np.pi)
            R = SO3.from_rpy(0, 0, yaw) @ SO3.from_rpy(*rng.normal(0, 0.05, 2), 0) @ LOOK_X
            yield (
                world,
                (default_camera(), wide)[k % 2],
                SE3(R, [*xy, rng.uniform(0.5, 2.0)]),
                2 - k // 2,
            )


def test_moderngl_backend_matches_the_numpy_oracle():
    """The GLSL shading, lens warp and area average reproduce the numpy renderer (the oracle)."""
    _require_gl()
    from robopercept.sim.datasets.jenga import render_jenga

    rows = []
    for world, cam, T, s in _world_views():
        scene = scene_from_world(world)
        a = render(scene, cam, T, supersample=s, backend="numpy")
        b = render(scene, cam, T, supersample=s, backend="moderngl")
        rows.append((world.name, *_agreement(a, b)))
    for i in range(3):
        a = render_jenga(3, i, backend="numpy")
        b = render_jenga(3, i, backend="moderngl")
        rows.append(("jenga", *_agreement(a, b)))
    for name, iou, moved, rel, over1, mean in rows:
        print(
            f"{name}: IoU {iou:.5f}, other instance {moved:.1e}, depth {rel:.1e}, > 1 grey {over1:.1e}, mean {mean:.4f}"
        )
        assert rel < 5e-6, (name, rel)  # float32 pixel ray x plane; grazing floors lose digits
        assert moved < 1e-4 and over1 < 5e-4 and mean < 0.01, (name, moved, over1, mean)
        # blocks touching within float32 round-off trade a few pixels along their seam
        assert iou > (0.97 if name == "jenga" else 0.995), (name, iou)
    # noise is added to the float image before quantisation, as in the numpy path
    world = load_scenario("office")
    T = SE3(LOOK_X, [9.5, 9.8, 1.2])
    a = render(scene_from_world(world), default_camera(), T, noise_std=2.0, backend="numpy")
    b = render(scene_from_world(world), default_camera(), T, noise_std=2.0, backend="moderngl")
    assert np.abs(a.image.astype(int) - b.image.astype(int)).mean() < 0.01
    # nothing in front of the camera
    away = SE3(SO3.from_rpy(0, 0, np.pi) @ LOOK_X, [-5.0, 0.0, 1.0])
    facade = scene_from_world(load_scenario("facade"))
    a = render(facade, default_camera(), away, backend="numpy")
    b = render(facade, default_camera(), away, backend="moderngl")
    assert (
        np.array_equal(a.instance, b.instance) and np.abs(a.image.astype(int) - b.image).max() <= 1
    )
    scene = scene_from_world(load_scenario("facade"))
    with pytest.raises(InvalidInputError, match="backend"):
        render(scene, default_camera(), SE3(LOOK_X, [2.0, 0.0, 2.0]), backend="vulkan")


def test_moderngl_caches_survive_many_image_sizes():
    """More image sizes than the framebuffer cache holds, in turn: evicting never releases a
    buffer the current render still uses (regression: the lens pass's buffer evicted the scene's)."""
    _require_gl()
    scene = scene_from_world(load_scenario("facade"))
    T = SE3(LOOK_X, [2.0, 0.0, 2.5])
    ref = None
    for k in range(12):
        w, h = 160 + 16 * (k % 9), 120 + 12 * (k % 9)
        cam = PinholeCamera(
            [[200.0, 0, (w - 1) / 2], [0, 200.0, (h - 1) / 2], [0, 0, 1]], np.zeros(5), (w, h)
        )
        res = render(scene, cam, T, backend="moderngl", supersample=1 + k % 2)
        assert res.image.shape == (h, w, 3) and (res.instance > 0).any()
        if k == 0:
            ref = res
    again = render(
        scene,
        PinholeCamera([[200.0, 0, 79.5], [0, 200.0, 59.5], [0, 0, 1]], np.zeros(5), (160, 120)),
        T,
        backend="moderngl",
        supersample=1,
    )
    assert np.array_equal(again.image, ref.image) and np.array_equal(again.instance, ref.instance)
