"""Simulated pushes of Jenga blocks, read by an FMA force sensor on the finger, with truth.

Quasi-static model. A tower of ``n_floors`` floors of three 75 x 25 x 15 mm blocks (thickness
varies by ``thickness_tol``), alternating direction. The floors above floor ``f`` rest on its
three blocks like a rigid plate (weight ``W``, centre of mass offset ``e`` across the floor):
the plate settles on the highest blocks, and the normal load of each block follows from force
and moment balance over the blocks in contact (stiff contacts, so a block lower than the plane
through its neighbours carries nothing — it is *free*). Pushing a block out needs the Coulomb
static friction of its top and bottom faces, ``F_s = mu_s (2 N + m g)``; once it slips the force
falls to the dynamic level ``mu_d / mu_s F_s``. The finger (stiffness ``finger_stiffness``)
approaches at ``push_speed``; the push stops when the block has moved ``push_distance`` or the
force reaches ``force_cap`` (the arm's own safety stop). A block is **stuck** (truth) when it
carries at least ``stuck_load`` N of the tower: pulling it out would drag the floors above.

The sensor reads the force through an FMA transfer whose real zero sits at about 15 % of
2^14 (the datasheet says 20 %: the seed's finding), with count noise and occasional stale
frames.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.sensors.fma import STATUS_STALE, FmaTransfer, encode_frames

__all__ = ["BLOCK_MASS", "JengaPush", "floor_loads", "simulate_jenga_pushes"]

#: kg of a 75 x 25 x 15 mm beech block (density ~600 kg/m^3)
BLOCK_MASS = 0.0169
_G = 9.81
_X = np.array([-0.025, 0.0, 0.025])  # block centres across a floor, m


@dataclass(frozen=True)
class JengaPush:
    """One simulated push with its truth.

    Attributes
    ----------
    floor, position, rebuild : int
        Floor (1 = bottom), block in the floor (0, 2 edges, 1 centre), tower rebuild.
    load : float
        N of tower weight the block carries.
    static_force, dynamic_force : float
        N needed to start it sliding / keep it sliding.
    stuck : bool
        Truth label (``load >= stuck_load``).
    stamps : (T,) float
        s from the start of the approach.
    force : (T,) float
        True force on the finger, N.
    frames : (T, 4) uint8
        What the FMA sensor sent (11-bit temperature bytes included).
    displacement : (T,) float
        m the block has moved.
    contact_stamp, slip_stamp : float or None
        s of first contact / of the slip (None if it never slipped).
    """

    floor: int
    position: int
    rebuild: int
    load: float
    static_force: float
    dynamic_force: float
    stuck: bool
    stamps: np.ndarray
    force: np.ndarray
    frames: np.ndarray
    displacement: np.ndarray
    contact_stamp: float
    slip_stamp: float | None

    @property
    def name(self) -> str:
        """``r{rebuild}-f{floor}-b{position}``."""
        return f"r{self.rebuild}-f{self.floor:02d}-b{self.position}"


def floor_loads(heights: np.ndarray, weight: float, offset: float) -> np.ndarray:
    """Normal loads (N) on a floor's three blocks under a rigid plate.

    Parameters
    ----------
    heights : (3,) array
        Top-face heights of the blocks, m.
    weight : float
        N resting on the floor.
    offset : float
        m; where the weight acts across the floor (0 = the centre block's axis).
    """
    h = np.asarray(heights, dtype=float)
    k = 1e7  # N/m: stiff contacts (loads then depend on geometry, not on k)
    best = None
    for size in (2, 3):
        for s in itertools.combinations(range(3), size):
            idx = list(s)
            x, hs = _X[idx], h[idx]
            # k * sum(h - z - th x) = W ; k * sum(x (h - z - th x)) = W e
            a = k * np.array([[len(idx), x.sum()], [x.sum(), (x * x).sum()]])
            b = np.array([k * hs.sum() - weight, k * (x * hs).sum() - weight * offset])
            try:
                z, th = np.linalg.solve(a, b)
            except np.linalg.LinAlgError:
                continue
            f = k * (h - z - th * _X)
            inside = f[idx] >= -1e-9
            outside = np.ones(3, bool)
            outside[idx] = False
            if inside.all() and np.all(f[outside] <= 1e-9):
                best = np.where(outside, 0.0, np.maximum(f, 0.0))
                break
        if best is not None:
            break
    if best is None:  # cannot happen for |offset| < 25 mm; keep the physics explicit
        raise InvalidInputError(f"no equilibrium for heights {h} and offset {offset}")
    return best


def simulate_jenga_pushes(
    *,
    n_floors: int = 16,
    floors: tuple[int, ...] = (4, 5, 6, 7, 8, 9, 10),
    rebuilds: int = 3,
    rate: float = 100.0,
    push_speed: float = 0.005,
    push_distance: float = 0.02,
    force_cap: float = 3.0,
    finger_stiffness: float = 300.0,
    thickness_tol: float = 0.001,
    com_sigma: float = 0.003,
    mu_static: tuple[float, float] = (0.3, 0.5),
    stuck_load: float = 0.25,
    sensor_noise: float = 0.004,
    stale_fraction: float = 0.01,
    zero_fraction: float = 0.15,
    transfer: FmaTransfer | None = None,
    seed: int | np.random.Generator = 0,
) -> list[JengaPush]:
    """The seed's experiment: every block of ``floors`` pushed, for ``rebuilds`` towers.

    Defaults give 63 pushes (3 blocks on each of floors 4-10 of a 16-floor tower, 3
    rebuilds) at 100 Hz. ``transfer`` is the sensor's *datasheet* transfer (default 5 N,
    option C); the simulated sensor's true zero is ``zero_fraction`` of 2^14 (+- 1 %).
    """
    if not min(floors) >= 1 and max(floors) < n_floors:
        raise InvalidInputError(f"floors must lie in 1..{n_floors - 1}, got {floors}")
    if rate <= 0 or push_speed <= 0 or finger_stiffness <= 0:
        raise InvalidInputError("rate, push_speed and finger_stiffness must be > 0")
    rng = make_rng(seed)
    tf = transfer or FmaTransfer()
    mg = BLOCK_MASS * _G
    pushes: list[JengaPush] = []
    for r in range(rebuilds):
        heights = 0.015 + rng.uniform(-thickness_tol, thickness_tol, size=(n_floors + 1, 3))
        true_zero = (zero_fraction + rng.uniform(-0.01, 0.01)) * (1 << 14)
        sensor = FmaTransfer(tf.force_range, tf.count_min, tf.count_max, offset=true_zero)
        for f in floors:
            weight = (n_floors - f) * 3 * mg
            loads = floor_loads(heights[f], weight, rng.normal(0.0, com_sigma))
            for b in range(3):
                mu_s = rng.uniform(*mu_static)
                mu_d = mu_s * rng.uniform(0.7, 0.85)
                fs = mu_s * (2 * loads[b] + mg)
                fd = mu_d * (2 * loads[b] + mg)
                p = _profile(
                    rng, rate, push_speed, push_distance, force_cap, finger_stiffness, fs, fd
                )
                t, force, disp, t_contact, t_slip = p
                meas = force + rng.normal(0.0, sensor_noise, size=force.shape)
                counts = sensor.counts(meas)
                status = np.zeros(t.size, np.int64)
                stale = rng.random(t.size) < stale_fraction
                stale[0] = False
                status[stale] = STATUS_STALE
                idx = np.arange(t.size)
                last_fresh = np.maximum.accumulate(np.where(stale, 0, idx))
                counts = counts[last_fresh]  # a stale frame repeats the previous count
                temp = 24.0 + 0.5 * np.sin(t / 7.0)
                frames = encode_frames(count=counts, status=status, temperature=temp)
                pushes.append(
                    JengaPush(
                        f,
                        b,
                        r,
                        float(loads[b]),
                        float(fs),
                        float(fd),
                        bool(loads[b] >= stuck_load),
                        t,
                        force,
                        frames,
                        disp,
                        t_contact,
                        t_slip,
                    )
                )
    return pushes


def _profile(
    rng: np.random.Generator,
    rate: float,
    v: float,
    distance: float,
    cap: float,
    k: float,
    fs: float,
    fd: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float | None]:
    gap = rng.uniform(0.001, 0.003)
    t_contact = gap / v
    t_ramp = fs / (k * v)  # time from contact to the static-friction peak
    slips = fs < cap
    t_end = t_contact + (t_ramp + distance / v if slips else cap / (k * v)) + 0.3
    t = np.arange(0.0, t_end, 1.0 / rate)
    x_finger = np.maximum(0.0, v * t - gap)
    force = np.minimum(k * x_finger, fs if slips else cap)
    disp = np.zeros_like(t)
    t_slip = None
    if slips:
        t_slip = t_contact + t_ramp
        after = t >= t_slip
        # sliding: compressed to fd, small stick-slip ripple, the block moves with the finger
        ripple = 0.04 * fd * np.sin(2 * np.pi * 6.0 * (t - t_slip)) * rng.uniform(0.5, 1.5)
        force[after] = fd + ripple[after]
        disp[after] = np.minimum(x_finger[after] - fd / k, distance)
        done = disp >= distance
        if done.any():  # the arm stops and retracts: force falls to 0
            i = int(np.argmax(done))
            force[i:] = fd * np.exp(-(t[i:] - t[i]) / 0.05)
    else:
        reached = force >= cap
        if reached.any():
            i = int(np.argmax(reached))
            force[i:] = cap * np.exp(-(t[i:] - t[i]) / 0.05)
    return t, force, disp, float(t_contact), t_slip
