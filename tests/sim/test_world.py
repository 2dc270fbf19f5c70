import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.sim.world import SCENARIOS, load_scenario, load_world

ROOM = """\
name: square
ceiling_height: 2.5
walls:
  - {points: [[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]], height: 2.5}
robot:
  start: [1.0, 1.0, 0.0]
  waypoints: [[3, 1], [3, 3]]
"""


def _write(tmp_path, text, name="w.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_packaged_scenarios():
    for name in SCENARIOS:
        w = load_scenario(name)
        assert w.name == name
    office = load_scenario("office")
    segs, _, _ = office.obstacles()
    lo, hi = segs.reshape(-1, 2).min(0), segs.reshape(-1, 2).max(0)
    assert np.allclose(hi - lo, [20, 15]) and 15 <= len(office.landmarks) <= 30
    assert len({w.surface.texture for w in office.walls}) >= 3 and len(office.boxes) >= 8
    assert len({lt.level for lt in office.lights}) >= 4
    store = load_scenario("store")
    assert sum(b.kind == "product" for b in store.boxes) >= 8
    facade = load_scenario("facade")
    t = facade.targets[0]
    assert t.kind == "facade" and len({win.area for win in t.windows}) >= 5
    assert sum(b.kind == "person" for b in facade.boxes) >= 3


def test_minimal_world(tmp_path):
    w = load_world(_write(tmp_path, ROOM))
    assert w.robot is not None and w.robot.waypoints.shape == (2, 2)
    np.testing.assert_allclose(w.clearance([[2.0, 2.0]]), [2.0])


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("name: x\nwalls: [\n", r"w\.yaml:\d+: invalid YAML"),
        (
            ROOM.replace("height: 2.5}", "height: 2.5, colour: [1, 2, 3]}"),
            r"w\.yaml:4: walls\[0\]\.colour: unknown key",
        ),
        (
            ROOM.replace("ceiling_height: 2.5", "ceiling_hieght: 2.5"),
            r"w\.yaml:2: ceiling_hieght: unknown key",
        ),
        (
            ROOM.replace("start: [1.0, 1.0, 0.0]", "start: [0.05, 1.0, 0.0]"),
            r"w\.yaml:6: robot\.start: robot start .* inside or within the robot radius",
        ),
        (
            ROOM.replace("[[3, 1], [3, 3]]", "[[3, 1], [4.1, 3]]"),
            r"w\.yaml:7: robot\.waypoints: robot waypoint 1",
        ),
        (
            ROOM.replace("height: 2.5}", "height: -1}"),
            r"w\.yaml:4: walls\[0\]\.height: expected a positive number",
        ),
        (
            ROOM.replace("height: 2.5}", "height: 2.5, texture: marble}"),
            r"walls\[0\]\.texture: unknown texture 'marble'",
        ),
        ("walls: []\n", r"w\.yaml:1: <top>: missing required key 'name'"),
        (
            ROOM + "landmarks:\n  - {id: 1, xy: [2, 2]}\n  - {id: 1, xy: [3, 2]}\n",
            r"w\.yaml:10: landmarks\[1\]\.id: duplicate landmark id 1",
        ),
        (  # reliability D34: -1 is the "unknown" id of every log
            ROOM + "landmarks:\n  - {id: -1, xy: [2, 2]}\n",
            r"w\.yaml:9: landmarks\[0\]\.id: expected an id in 0 \.\. 2\^53 - 1, got -1",
        ),
        (  # reliability D34: a 1.6 KB alias bomb is refused at once
            "a: &a [x, x, x, x, x, x, x, x, x]\n"
            + "".join(
                f"{chr(98 + k)}: &{chr(98 + k)} [{', '.join(['*' + chr(97 + k)] * 9)}]\n"
                for k in range(8)
            ),
            r"invalid YAML: expands to more than 100000 values through aliases",
        ),
    ],
)
def test_bad_world_files(tmp_path, text, pattern):
    with pytest.raises(InvalidInputError, match=pattern):
        load_world(_write(tmp_path, text))


def test_path_through_wall_and_unknown_scenario(tmp_path):
    text = ROOM.replace("walls:\n", "walls:\n  - {points: [[2, 0], [2, 2]]}\n")
    with pytest.raises(InvalidInputError, match=r"crosses obstacle segment|passes"):
        load_world(_write(tmp_path, text))
    with pytest.raises(InvalidInputError, match="expected one of office, store, facade"):
        load_scenario("warehouse")
    with pytest.raises(InvalidInputError, match="no such file"):
        load_world(tmp_path / "missing.yaml")


@pytest.mark.parametrize(
    ("sensors", "pattern"),
    [
        ("  laser: {beams: 0}\n", r"w\.yaml:9: sensors\.laser\.beams: expected >= 1, got 0"),
        (
            "  laser:\n    beams: 90\n    fov: -1.0\n",
            r"w\.yaml:11: sensors\.laser\.fov: expected 0 < fov",
        ),
        ("  landmarks: {fov: -0.5}\n", r"w\.yaml:9: sensors\.landmarks\.fov"),
        ("  laser: {beams: 2.5}\n", r"sensors\.laser\.beams: expected an integer"),
        ("  sonar: {beams: 8}\n", r"w\.yaml:9: sensors\.sonar: unknown key"),
        ("  panorama: {vfov: 4.0}\n", r"sensors\.panorama\.vfov"),
    ],
)
def test_bad_sensor_settings(tmp_path, sensors, pattern):
    with pytest.raises(InvalidInputError, match=pattern):
        load_world(_write(tmp_path, ROOM + "sensors:\n" + sensors))


def test_sensor_settings_are_used(tmp_path):
    from robopercept.sim.run import simulate

    w = load_world(
        _write(
            tmp_path,
            ROOM
            + "sensors:\n  laser: {beams: 90, max_range: 5.0}\n  landmarks: {identities: false}\n",
        )
    )
    assert w.sensors["laser"].beams == 90
    simulate(w, tmp_path / "run", steps=3, seed=0)
    import numpy as np

    with np.load(tmp_path / "run" / "scans.npz") as z:
        assert z["range"].shape == (3, 90)


def test_truth_occupancy_marks_shelves_and_products_and_nothing_else():
    world = load_scenario("store")
    grid = world.occupancy(0.05)
    assert grid.shape == (200, 240)
    occ = grid.probability() > 0.5
    rng = np.random.default_rng(0)
    xy = rng.uniform([0.2, 0.2], [11.8, 9.8], size=(4000, 2))
    rc, inside = grid.world_to_cell(xy)
    assert inside.all()
    truth = (world.clearance(xy) < 0) | world.inside_solid(xy)
    cell = occ[rc[:, 0], rc[:, 1]]
    # inside geometry is always occupied; free points are occupied only within a cell of an edge
    assert cell[truth].all()
    near = world.clearance(xy) < 0.05 * np.sqrt(2)
    assert not cell[~truth & ~near].any()
    assert world.inside_solid(np.array([[6.0, 2.0], [3.0, 2.45], [1.0, 1.0]])).tolist() == [
        True,
        True,
        False,
    ]


def test_clearance_inside_stacked_boxes_and_after_the_world_changes(tmp_path):
    """Negative inside a footprint however many boxes share it (a box stacked on another flipped
    the sign back before), equal to the per-box reference on random points of every scenario,
    and the cached geometry follows boxes added to the world."""
    from robopercept.sim.world import Box, Surface, _in_footprint

    w = load_world(_write(tmp_path, ROOM))
    wood = Surface(np.array([120.0, 90.0, 60.0]))
    low = Box(np.array([2.0, 2.0]), np.array([0.6, 0.4]), 0.5, 0.3, wood)
    top = Box(np.array([2.0, 2.0]), np.array([0.6, 0.4]), 0.4, 0.3, wood, z0=0.5)
    before = w.clearance([[2.0, 2.0]])[0]
    w.boxes.append(low)
    one = w.clearance([[2.0, 2.0]])[0]
    w.boxes.append(top)
    two = w.clearance([[2.0, 2.0]])[0]
    assert before > 1.0 and -0.2 - 1e-9 < one < 0 and two == one
    assert len(w.obstacles()[0]) == 4 + 4 + 4 and w.inside_solid([[2.0, 2.0]])[0]
    for name in SCENARIOS:
        world = load_scenario(name)
        ext = world.extent()
        xy = np.random.default_rng(1).uniform(ext[:, 0], ext[:, 1], (3000, 2))
        inside = np.zeros(len(xy), bool)
        for b in world.boxes:
            inside |= _in_footprint(b.footprint(), xy)
        for pts, ins in ((xy, inside), (xy[:50], inside[:50])):  # both of _in_boxes' paths
            assert np.array_equal(world._in_boxes(pts), ins)
            assert np.all(world.clearance(pts)[ins] < 0) and ins.any()
