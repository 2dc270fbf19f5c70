import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError, ShapeError
from robopercept.geometry import SE2, SE3
from robopercept.types import (
    Detections,
    Frame,
    Gaussian,
    GridMap,
    Landmarks,
    ParticleSet,
    PoseWithCovariance,
    RangeScan,
    Tracks,
    Trajectory,
)


def _dets(n, offset=0.0):
    xy = np.arange(n, dtype=float)[:, None] + offset
    return Detections(
        np.hstack([xy, xy, xy + 2, xy + 3]),
        score=np.linspace(0.1, 0.9, n),
        class_id=np.arange(n) % 2,
        polygon=[np.zeros((4, 2)) + i for i in range(n)],
        data={"area_m2": np.arange(n) * 1.5},
    )


def test_detections_indexing_and_concat():
    d = _dets(5)
    sel = d[d.score > 0.4]
    assert len(sel) == 3 and sel.data["area_m2"].tolist() == [3.0, 4.5, 6.0]
    assert len(sel.polygon) == 3 and sel.polygon[0][0, 0] == 2
    assert len(d[[0, 4]]) == 2 and len(d[1:3]) == 2 and len(d[0]) == 1
    c = Detections.concat([d, _dets(2, 10.0)])
    assert len(c) == 7 and c.xyxy[5, 0] == 10.0 and len(c.polygon) == 7
    e = Detections.empty()
    assert len(e) == 0 and e.center.shape == (0, 2)
    assert len(Detections.concat([e, e])) == 0
    assert len(e[np.zeros(0, dtype=bool)]) == 0
    np.testing.assert_allclose(d.area, 6.0)


def test_detections_validation():
    with pytest.raises(InvalidInputError, match="box 0 has x2 < x1"):
        Detections([[5, 0, 1, 1]])
    with pytest.raises(InvalidInputError, match="finite"):
        Detections([[0, 0, np.nan, 1]])
    with pytest.raises(ShapeError, match="score"):
        Detections([[0, 0, 1, 1]], score=[0.1, 0.2])
    with pytest.raises(InvalidInputError, match="integers"):
        Detections([[0, 0, 1, 1]], class_id=[0.5])
    with pytest.raises(ShapeError, match=r"mask"):
        Detections([[0, 0, 1, 1]], mask=np.zeros((2, 4, 4), bool))
    with pytest.raises(ShapeError, match=r"mask: expected shape \(5,\)"):
        _dets(5)[np.ones(3, bool)]
    with pytest.raises(InvalidInputError, match="data keys differ"):
        Detections.concat([_dets(1), Detections.empty()])


def test_tracks():
    t = Tracks([[0, 0, 1, 1], [1, 1, 2, 2]], track_id=[7, 9], hits=[3, 1])
    assert t[t.track_id == 9].hits.tolist() == [1]
    assert len(Tracks.concat([t, Tracks.empty()])) == 2
    with pytest.raises(InvalidInputError, match="track_id"):
        Tracks([[0, 0, 1, 1]])


def test_frame():
    f = Frame(np.zeros((4, 6, 3), np.uint8), stamp=1.5)
    assert f.size == (6, 4) and f.gray.shape == (4, 6)
    with pytest.raises(InvalidInputError, match="uint8"):
        Frame(np.zeros((4, 6), np.float32))
    with pytest.raises(ShapeError):
        Frame(np.zeros((4, 6, 4), np.uint8))


def test_gaussian_and_particles():
    g = Gaussian([0.0, 0.0], np.diag([4.0, 1.0]))
    np.testing.assert_allclose(g.mahalanobis2([[2.0, 0.0], [0.0, 1.0]]), [1.0, 1.0])
    with pytest.raises(InvalidInputError, match="positive semi-definite"):
        Gaussian([0, 0], [[1, 0], [0, -1]])
    with pytest.raises(InvalidInputError, match="symmetric"):
        Gaussian([0, 0], [[1, 0.5], [0, 1]])
    p = ParticleSet(np.arange(8.0).reshape(4, 2), [0.0, 0.0, np.log(2.0), -np.inf])
    np.testing.assert_allclose(p.weights, [0.25, 0.25, 0.5, 0.0])
    assert p.ess == pytest.approx(1 / (0.0625 * 2 + 0.25))
    np.testing.assert_allclose(
        p.mean(), [0.25 * 0 + 0.25 * 2 + 0.5 * 4, 0.25 * 1 + 0.25 * 3 + 0.5 * 5]
    )
    dead = ParticleSet(np.zeros((3, 2)), np.full(3, -np.inf))
    assert dead.degenerate and np.allclose(dead.weights, 1 / 3)
    with pytest.raises(InvalidInputError, match=r"NaN|nan"):
        ParticleSet(np.zeros((2, 2)), [0.0, np.nan])
    assert len(p[p.weights > 0.1]) == 3


def test_pose_with_covariance():
    T = SE2(1.0, 2.0, 0.5)
    cov = np.diag([0.1, 0.2, 0.05])
    pc = PoseWithCovariance(T, cov)
    back = PoseWithCovariance.from_left(T, pc.to_left())
    np.testing.assert_allclose(back.cov, cov, atol=1e-12)
    samples = pc.sample(4000, np.random.default_rng(0))
    xi = np.array([(T.inverse() @ s).log() for s in samples])
    np.testing.assert_allclose(np.cov(xi.T), cov, atol=0.01)
    PoseWithCovariance(SE3(), np.eye(6))
    with pytest.raises(ShapeError):
        PoseWithCovariance(SE3(), np.eye(3))


def test_landmarks():
    lm = Landmarks([3, 1, 2], xy=[[0, 0], [1, 1], [2, 2]])
    assert lm.by_id([2, 3]).xy.tolist() == [[2, 2], [0, 0]]
    with pytest.raises(InvalidInputError, match="unknown landmark id 5"):
        lm.by_id([5])
    with pytest.raises(InvalidInputError, match="unique"):
        Landmarks([1, 1], xy=[[0, 0], [1, 1]])
    with pytest.raises(InvalidInputError, match="exactly one"):
        Landmarks([1], xy=[[0, 0]], xyz=[[0, 0, 0]])
    assert Landmarks.concat([lm, Landmarks([9], xy=[[5, 5]])]).ids.tolist() == [3, 1, 2, 9]
    assert Landmarks.empty(3).dim == 3


def test_range_scan():
    s = RangeScan(np.linspace(-1, 1, 5), [1.0, np.nan, 2.0, 3.0, 0.5], range_var=np.full(5, 0.01))
    assert s.valid.tolist() == [True, False, True, True, True]
    assert s.points().shape == (4, 2)
    assert len(s[s.valid]) == 4
    with pytest.raises(InvalidInputError, match="beam 0"):
        RangeScan([0.0], [-1.0])
    with pytest.raises(InvalidInputError):
        RangeScan([0.0], [np.inf])


def test_trajectory():
    tr = Trajectory([0.0, 1.0, 2.0], [[0, 0, 0], [1, 0, 0], [2, 0, np.pi / 2]])
    mid = tr.interpolate([0.5, 1.5])
    np.testing.assert_allclose(mid.poses[0], [0.5, 0, 0], atol=1e-12)
    assert mid.poses[1, 2] == pytest.approx(np.pi / 4)
    with pytest.raises(InvalidInputError, match=r"stamp\[2\] = 0.5 < stamp\[1\] = 1.0"):
        Trajectory([0.0, 1.0, 0.5], np.zeros((3, 3)))
    t3 = Trajectory([0.0], [[0, 0, 0, 0, 0, 0, 2.0]])
    np.testing.assert_allclose(t3.poses[0, 3:], [0, 0, 0, 1])
    assert isinstance(t3.pose(0), SE3)
    assert len(Trajectory.empty()) == 0


def test_gridmap():
    g = GridMap.zeros(2.0, 1.0, 0.1, origin=SE2(-1.0, -0.5, 0.0))
    assert g.shape == (10, 20)
    rc, inside = g.world_to_cell([[0.0, 0.0], [5.0, 0.0]])
    assert rc[0].tolist() == [5, 10] and inside.tolist() == [True, False]
    np.testing.assert_allclose(g.cell_to_world(rc[:1]), [[0.05, 0.05]])
    np.testing.assert_allclose(g.probability(), 0.5)
    r = GridMap.zeros(1, 1, 0.5, reflection=True)
    r.hits[0, 0], r.misses[0, 0] = 3, 1
    assert r.probability()[0, 0] == 0.75 and r.probability()[1, 1] == 0.5
    with pytest.raises(InvalidInputError, match="together"):
        GridMap(SE2(), 0.1, hits=np.zeros((2, 2)))
