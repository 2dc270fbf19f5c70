import numpy as np
import pytest
from scipy import stats

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE2, angle_diff
from robopercept.sim import (
    LaserScanner,
    cast_rays,
    odometry_from_poses,
    sample_odometry,
    unicycle_step,
)
from robopercept.sim.motion import odometry_noise_std


def _polygon(pts):
    pts = np.asarray(pts, float)
    return np.concatenate([pts, np.roll(pts, -1, axis=0)], axis=1)


SQUARE = _polygon([(0, 0), (4, 0), (4, 4), (0, 4)])
L_ROOM = _polygon([(0, 0), (6, 0), (6, 3), (3, 3), (3, 6), (0, 6)])


def test_square_room_matches_analytic():
    o = np.array([1.0, 1.5])
    ang = np.linspace(-np.pi, np.pi, 3601)[:-1]
    r, idx = cast_rays(o, ang, SQUARE)
    c, s = np.cos(ang), np.sin(ang)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (4 - o[0]) / c, np.where(c < 0, -o[0] / c, np.inf))
        ty = np.where(s > 0, (4 - o[1]) / s, np.where(s < 0, -o[1] / s, np.inf))
    np.testing.assert_allclose(r, np.minimum(tx, ty), rtol=0, atol=1e-9)
    assert (idx >= 0).all()


def test_l_room_hand_derived():
    cases = [
        ((1, 1), 0.0, 5.0),
        ((1, 1), np.pi / 2, 5.0),
        ((1, 1), np.pi, 1.0),
        ((1, 1), -np.pi / 2, 1.0),
        ((1, 2), np.pi / 4, 2 * np.sqrt(2)),  # y = x + 1 meets the inner wall x = 3 at y = 4
        ((5, 1), np.pi / 2, 2.0),  # short wing: ceiling of the L at y = 3
        ((1, 5), 0.0, 2.0),  # tall wing: inner wall x = 3
        ((4, 2), np.arctan2(1, -1), np.sqrt(2)),  # towards the reflex corner (3, 3)
    ]
    for o, a, expect in cases:
        r, _ = cast_rays(np.array(o, float), np.array([a]), L_ROOM)
        assert r[0] == pytest.approx(expect, abs=1e-9), (o, a)


def test_max_range_and_no_walls():
    r, idx = cast_rays(np.array([1.0, 1.5]), np.array([0.0, np.pi]), SQUARE, max_range=2.0)
    assert np.isnan(r[0]) and idx[0] == -1 and r[1] == pytest.approx(1.0)
    r, idx = cast_rays(np.zeros(2), np.zeros(3), np.zeros((0, 4)))
    assert np.isnan(r).all() and (idx == -1).all()


def test_laser_scanner():
    las = LaserScanner(beams=180, fov=np.pi, max_range=10.0, sigma=0.01, dropout=0.1)
    scan, true = las.scan(np.array([2.0, 2.0, np.pi / 2]), SQUARE, rng=np.random.default_rng(0))
    assert len(scan) == 180 and scan.bearing[0] == pytest.approx(-np.pi / 2)
    assert 0.03 < np.mean(~scan.valid) < 0.2
    v = scan.valid
    z = (scan.range[v] - true[v]) / 0.01
    assert abs(z.mean()) < 0.3 and 0.8 < z.std() < 1.2
    full = LaserScanner(beams=360)
    assert len(np.unique(np.round(full.bearings, 12))) == 360
    for bad in (dict(beams=0), dict(fov=-1.0), dict(max_range=0.0), dict(dropout=1.0)):
        with pytest.raises(InvalidInputError):
            LaserScanner(**bad)


def test_unicycle_matches_se2_exponential():
    p = np.array([[1.0, 2.0, 0.3], [0.0, 0.0, -2.0], [5.0, 1.0, 3.0]])
    v, w, dt = np.array([1.0, 0.5, 2.0]), np.array([0.4, 0.0, -1.2]), 0.7
    out = unicycle_step(p, v, w, dt)
    for i in range(3):
        ref = SE2(*p[i]) @ SE2.exp([v[i] * dt, 0.0, w[i] * dt])
        assert SE2(*out[i]).allclose(ref, 1e-12)


def test_odometry_round_trip():
    rng = np.random.default_rng(1)
    a = np.column_stack([rng.uniform(-5, 5, (100, 2)), rng.uniform(-np.pi, np.pi, 100)])
    b = np.column_stack([a[:, :2] + rng.normal(0, 0.3, (100, 2)), rng.uniform(-np.pi, np.pi, 100)])
    od = odometry_from_poses(a, b)
    # applying (rot1, trans, rot2) to a gives b
    th = a[:, 2] + od[:, 0]
    rec = np.column_stack(
        [a[:, 0] + od[:, 1] * np.cos(th), a[:, 1] + od[:, 1] * np.sin(th), th + od[:, 2]]
    )
    np.testing.assert_allclose(rec[:, :2], b[:, :2], atol=1e-12)
    np.testing.assert_allclose(angle_diff(rec[:, 2], b[:, 2]), 0, atol=1e-12)


def test_odometry_noise_matches_alphas_chi_square():
    rng = np.random.default_rng(2)
    n = 10_000
    true = np.column_stack(
        [rng.uniform(-0.3, 0.3, n), rng.uniform(0.0, 0.5, n), rng.uniform(-0.3, 0.3, n)]
    )
    alpha = (0.05, 0.01, 0.02, 0.005)
    noisy = sample_odometry(true, alpha, rng)
    err = noisy - true
    err[:, [0, 2]] = angle_diff(noisy[:, [0, 2]], true[:, [0, 2]])
    z = err / odometry_noise_std(true, alpha)
    chi2 = float(np.sum(z**2))
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], 3 * n)
    assert lo < chi2 < hi
    for k in range(3):  # each component separately
        lo, hi = stats.chi2.ppf([0.0005, 0.9995], n)
        assert lo < np.sum(z[:, k] ** 2) < hi
        assert abs(z[:, k].mean()) < 4 / np.sqrt(n)
    # a wrong alpha is detected by the same test
    z_wrong = err / odometry_noise_std(true, (0.025, 0.005, 0.01, 0.0025))
    assert np.sum(z_wrong**2) > stats.chi2.ppf(0.9995, 3 * n)
    with pytest.raises(InvalidInputError, match="non-negative"):
        sample_odometry(true, (-1, 0, 0, 0), rng)
