"""ViSP .cao models: every section read and written back, ViSP's commented example layout,
hierarchical load() with placements, clear errors, and the Jenga block against its real CAD."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tests.conftest import need_dataset

from robopercept.core.errors import DatasetFormatError
from robopercept.geometry import SE3, SO3
from robopercept.io.cao import CaoLoad, cuboid_model, parse_cao, read_cao, write_cao

# every section, parameters (quoted names with spaces), comments anywhere, blank lines
EVERY_SECTION = """V1
# a hand-written model: a square plate with a post and a ring
load("sub.cao", t=[0.1 0 0], tu=[0 0 1.5707963267948966])

# 3D Points
6   # number of points
0 0 0
0.2 0 0
0.2 0.2 0      # point 2
0 0.2 0
0.1 0.1 0
0.1 0.1 0.3
# 3D Lines
4
0 1 name=edge_a useLod=true minLineLengthThreshold=40
1 2
2 3 name="long edge # not a comment"
3 0
# Faces from 3D lines
1
4 0 1 2 3 name=plate_from_lines
# Faces from 3D points
1
4 0 1 2 3 name="plate top" minPolygonAreaThreshold=2500
# 3D cylinders
1
4 5 0.02 name=post
# 3D circles
1
0.05 5 0 1 name=ring
"""

SUB = """V1
3
0 0 0
0.01 0 0
0 0.01 0
0
0
1
3 0 1 2 name=tri
"""

# the layout of ViSP's tutorial models: counts and entries with trailing comments, no
# parameters, sections stop after the faces from points (an old file)
VISP_STYLE = """V1
# 3D Points
8                  # Number of points
0     0      0     # Point 0: X Y Z
0     0     -0.08
0.165 0     -0.08
0.165 0      0
0.165 0.068  0
0.165 0.068 -0.08
0     0.068 -0.08
0     0.068  0     # Point 7
# 3D Lines
0                  # Number of lines
# Faces from 3D lines
0                  # Number of faces defined by lines
# Faces from 3D points
6                  # Number of faces defined by points
4 0 1 2 3          # Face 0: [number of points] [index of the 3D points]...
4 1 6 5 2
4 4 5 6 7
4 0 3 4 7
4 5 4 3 2
4 0 7 6 1          # Face 5
"""


def test_every_section_round_trips(tmp_path: Path) -> None:
    m = parse_cao(EVERY_SECTION)
    assert m.points.shape == (6, 3) and len(m.lines) == 4 and len(m.line_faces) == 1
    assert m.lines[0].params == {"name": "edge_a", "useLod": "true", "minLineLengthThreshold": "40"}
    assert m.lines[2].params["name"] == "long edge # not a comment"
    assert m.point_faces[0].name == "plate top"
    assert m.cylinders[0].radius == 0.02 and (m.cylinders[0].p1, m.cylinders[0].p2) == (4, 5)
    assert (m.circles[0].radius, m.circles[0].center) == (0.05, 5)
    assert m.loads == (CaoLoad("sub.cao", (0.1, 0.0, 0.0), (0.0, 0.0, np.pi / 2)),)
    f = write_cao(m, tmp_path / "m.cao")
    again = parse_cao(f.read_text())
    assert np.array_equal(again.points, m.points)
    for attr in ("lines", "line_faces", "point_faces", "cylinders", "circles"):
        assert getattr(again, attr) == getattr(m, attr), attr
    assert again.loads[0].path == "sub.cao"
    assert np.allclose(again.loads[0].tu, m.loads[0].tu, atol=1e-8)
    assert write_cao(again, tmp_path / "n.cao").read_text() == f.read_text()  # a fixed point
    # the face from lines is the same polygon as the face from points
    a, b = m.polygons()
    assert np.allclose(a, b)


def test_visp_layout_with_trailing_comments() -> None:
    m = parse_cao(VISP_STYLE)
    assert m.points.shape == (8, 3) and len(m.point_faces) == 6
    assert not m.lines and not m.cylinders and not m.circles
    assert len(m.edges()) == 12  # a box
    assert np.allclose(m.points.max(0) - m.points.min(0), [0.165, 0.068, 0.08])


def test_hierarchical_load_places_the_sub_model(tmp_path: Path) -> None:
    (tmp_path / "sub.cao").write_text(SUB)
    (tmp_path / "main.cao").write_text(EVERY_SECTION)
    m = read_cao(tmp_path / "main.cao")
    assert len(m.points) == 9 and len(m.point_faces) == 2 and not m.loads
    T = SE3(SO3.exp([0, 0, np.pi / 2]), [0.1, 0, 0])
    assert np.allclose(m.points[6:], T.act(parse_cao(SUB).points))
    assert m.point_faces[1].indices == (6, 7, 8) and m.point_faces[1].name == "tri"
    flat = read_cao(tmp_path / "main.cao", resolve=False)
    assert len(flat.points) == 6 and len(flat.loads) == 1
    (tmp_path / "loop.cao").write_text('V1\nload("loop.cao")\n0\n')
    with pytest.raises(DatasetFormatError, match="cycle"):
        read_cao(tmp_path / "loop.cao")
    (tmp_path / "missing.cao").write_text('V1\nload("nowhere.cao")\n0\n')
    with pytest.raises(DatasetFormatError, match=r"nowhere\.cao"):
        read_cao(tmp_path / "missing.cao")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("V2\n0\n", "V1"),
        ("V1\n2\n0 0 0\n", "ends where a 3D point"),
        ("V1\n1\n0 0 x\n", "expected numbers"),
        ("V1\n1\n0 0 nan\n", "not finite"),
        ("V1\n2\n0 0 0\n1 1 1\n1\n0 2\n", "index 2 out of range"),
        ("V1\n3\n0 0 0\n1 0 0\n0 1 0\n0\n0\n1\n4 0 1 2\n", "expected 'n i1"),
        ("V1\n0\n0\n0\n0\n0\n0\nextra\n", "after the last section"),
        ("V1\nthree\n", "number of 3D points"),
    ],
)
def test_malformed_files_name_the_line(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.cao"
    p.write_text(text)
    with pytest.raises(DatasetFormatError, match=match) as e:
        read_cao(p)
    assert str(p) in str(e.value)


def test_cuboid_faces_point_outwards_and_models_merge() -> None:
    m = cuboid_model((0.075, 0.025, 0.015))
    centres = np.array([p.mean(0) for p in m.polygons()])
    n = m.face_normals()
    assert np.all(np.sum(n * centres, axis=1) > 0)  # each normal points away from the centre
    assert np.allclose(np.abs(n).sum(1), 1.0)
    two = m.merged(m.transformed(SE3(SO3.exp([0, 0, 0]), [0, 0.026, 0])))
    assert len(two.points) == 16 and two.point_faces[6].indices == tuple(
        i + 8 for i in m.point_faces[0].indices
    )


def test_jenga_block_model_agrees_with_the_real_cad() -> None:
    """The block we model (75 x 25 x 15 mm) is the real project's STL: same extents, and every
    STL vertex on the surface of our cuboid."""
    trimesh = pytest.importorskip("trimesh")
    from robopercept.sim.datasets.jenga import BLOCK

    stl = trimesh.load(need_dataset("jenga_real") / "single_block_x_m.stl")
    v = np.asarray(stl.vertices)
    ext = v.max(0) - v.min(0)
    assert np.allclose(ext, BLOCK, atol=1e-6), ext
    m = cuboid_model(BLOCK)
    centred = v - (v.max(0) + v.min(0)) / 2
    half = np.array(BLOCK) / 2
    on_face = np.isclose(np.abs(centred), half, atol=1e-6).any(1)
    assert on_face.all() and np.allclose(m.points.max(0), half)
    tower = trimesh.load(need_dataset("jenga_real") / "jenga_tower_side_xy_m.stl")
    t_ext = np.asarray(tower.vertices).max(0) - np.asarray(tower.vertices).min(0)
    # 12 levels of 15 mm, three 25 mm blocks across = one block's length
    assert np.allclose(t_ext, [BLOCK[0], BLOCK[0], 12 * BLOCK[2]], atol=1e-6), t_ext
