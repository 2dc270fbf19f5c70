"""Rendered Jenga towers with domain randomisation, for instance segmentation.

A tower of 8-18 levels of three 75 x 25 x 15 mm blocks, alternating direction (world z up,
level 0 on the table at z = 0, even levels' blocks along x). Per block: 10 % missing, 12 %
pushed out along its long axis by 5-30 mm (never both in one level's three slots), millimetre
placement jitter and up to 1.5 deg of yaw, 25 % painted (a random plain colour) else wood of a
random tone and grain. Per image: camera 0.35-0.75 m away at a random azimuth and 0-40 deg
elevation looking at a random height of the tower, one of six lenses (focal length 500, 560 or
620 px at 640 px width, k1 -0.08 or 0), a table and a backdrop with random texture and colour
(or a random crop of a user's photo), dark seams where blocks touch (real blocks' chamfers
and gaps; the flat-shaded render has none), brightness, colour cast, gamma, blur and noise.

Every sample carries its truth: the instance image (visible masks, occlusion-aware by the
z-buffer), depth (m), and per block its level, slot, pose ``world_T_block``, push (m) and paint.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.geometry import SE3
from robopercept.sim.datasets.scenes import SampleObject, sensor_effects
from robopercept.sim.render import Material, Scene, render

__all__ = [
    "BLOCK",
    "JengaBlock",
    "JengaSample",
    "add_backdrop",
    "add_seams",
    "look_at",
    "random_tower",
    "render_jenga",
    "tower_scene",
]

#: block size (length, width, height) in m
BLOCK = (0.075, 0.025, 0.015)
_WOOD = np.array([214.0, 178.0, 128.0])
_BACK_TEXTURES = ("plain", "plaster", "concrete", "brick", "tiles", "poster", "carpet")


@dataclass(frozen=True)
class JengaBlock:
    """One block of a tower.

    One block of a tower: ``level`` (0 = bottom), ``slot`` (0-2 across the level), its pose
    ``world_T_block`` (block frame: x along the length), ``push`` m out along x, ``painted``.
    """

    level: int
    slot: int
    world_T_block: SE3
    push: float
    painted: bool
    color: tuple[float, float, float]


@dataclass(frozen=True)
class JengaSample:
    """A rendered tower image with its truth.

    A rendered image with truth: BGR ``image (H, W, 3)`` uint8, ``depth (H, W)`` m (inf
    where nothing), ``instance (H, W)`` int32 (block ``k`` is id ``k + 1``; table and backdrop
    0), the ``blocks``, the camera and its pose.
    """

    image: np.ndarray
    depth: np.ndarray
    instance: np.ndarray
    blocks: list[JengaBlock]
    camera: PinholeCamera
    world_T_camera: SE3

    @property
    def objects(self) -> list[SampleObject]:
        """The blocks as annotated objects (category 1), truth level, slot, push, paint, pose."""
        return [
            SampleObject(
                1,
                {
                    "block": k,
                    "level": b.level,
                    "slot": b.slot,
                    "push_m": round(b.push, 6),
                    "painted": b.painted,
                    "world_T_block": [
                        round(float(v), 9) for v in b.world_T_block.as_matrix().ravel()
                    ],
                },
            )
            for k, b in enumerate(self.blocks)
        ]


def look_at(eye: np.ndarray, target: np.ndarray, roll: float = 0.0) -> SE3:
    """Camera pose looking from ``eye`` at ``target``.

    ``world_T_camera`` of an optical frame (x right, y down, z forward) at ``eye`` looking at
    ``target`` with world z up (``roll`` rad about the view axis).
    """
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return SE3.from_matrix(T)


def _rz(yaw: float, t: np.ndarray) -> SE3:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = t
    return SE3.from_matrix(T)


def random_tower(rng: np.random.Generator, levels: tuple[int, int] = (8, 18)) -> list[JengaBlock]:
    """Blocks of a random tower (see the module docstring for the distributions)."""
    n = int(rng.integers(levels[0], levels[1] + 1))
    _, width, height = BLOCK
    blocks = []
    for lv in range(n):
        along_x = lv % 2 == 0
        state = rng.choice(3, size=3, p=[0.78, 0.10, 0.12])  # 0 normal, 1 missing, 2 pushed
        if lv == n - 1 or lv == 0:
            state[state == 1] = 0  # a tower stands on and ends with full levels
        if np.count_nonzero(state) > 1:  # at most one odd block per level
            keep = int(rng.integers(3))
            state[np.arange(3) != keep] = 0
        for slot in range(3):
            if state[slot] == 1:
                continue
            push = (
                float(rng.uniform(0.005, 0.03)) * rng.choice([-1, 1]) if state[slot] == 2 else 0.0
            )
            off = (slot - 1) * (width + 0.0008) + rng.normal(0, 0.0006)
            along = rng.normal(0, 0.0008) + push
            t = np.array([along, off, 0.0]) if along_x else np.array([off, along, 0.0])
            t[2] = lv * height + height / 2
            yaw = (0.0 if along_x else np.pi / 2) + np.deg2rad(rng.uniform(-1.5, 1.5))
            painted = bool(rng.random() < 0.25)
            if painted:
                color = tuple(float(c) for c in rng.uniform(20, 240, 3))
            else:
                color = tuple(float(c) for c in np.clip(_WOOD * rng.uniform(0.8, 1.1, 3), 0, 255))
            blocks.append(JengaBlock(lv, slot, _rz(yaw, t), push, painted, color))
    return blocks


def tower_scene(blocks: list[JengaBlock], rng: np.random.Generator) -> Scene:
    """A scene of the ``blocks`` (instance ``k + 1`` for block ``k``) on a random table."""
    sc = Scene()
    for k, b in enumerate(blocks):
        tex = "plain" if b.painted else "wood"
        m = sc.material(Material(b.color, tex, float(rng.uniform(0.3, 0.8))))
        inst = sc.instance(f"block:{k}")
        assert inst == k + 1
        sc.add_cuboid(b.world_T_block, BLOCK, m, inst, bottom=False)
    # table (a large quad just below z = 0)
    table = sc.material(
        Material(
            tuple(float(c) for c in rng.uniform(40, 230, 3)),
            str(rng.choice(["wood", "plain", "concrete", "carpet", "tiles"])),
            float(rng.uniform(0.1, 0.6)),
        )
    )
    e = 1.5
    sc.add_quad(
        np.array([[-e, -e, -0.0005], [e, -e, -0.0005], [e, e, -0.0005], [-e, e, -0.0005]]),
        np.array([[0, 0], [2 * e, 0], [2 * e, 2 * e], [0, 2 * e]]),
        table,
        0,
    )
    return sc


def add_backdrop(sc: Scene, rng: np.random.Generator, eye: np.ndarray, target: np.ndarray) -> None:
    """Add a random wall 0.6-1.5 m behind ``target`` as seen from ``eye``, facing the camera."""
    back = sc.material(
        Material(
            tuple(float(c) for c in rng.uniform(30, 240, 3)),
            str(rng.choice(_BACK_TEXTURES)),
            float(rng.uniform(0.1, 0.8)),
        )
    )
    d = (target - eye)[:2]
    d /= np.linalg.norm(d)
    c0 = np.r_[target[:2] + d * rng.uniform(0.6, 1.5), 0.0]
    side = np.r_[-d[1], d[0], 0.0] * 2.0
    sc.add_quad(
        np.array([c0 - side, c0 + side, c0 + side + [0, 0, 2.0], c0 - side + [0, 0, 2.0]]),
        np.array([[0, 0], [4.0, 0], [4.0, 2.0], [0, 2.0]]),
        back,
        0,
    )


def add_seams(img: np.ndarray, instance: np.ndarray, factor: float) -> None:
    """Darken (in place, by ``factor``) the pixels where two blocks touch in ``instance``.

    Real blocks have chamfered edges and gaps that show as dark lines; the flat-shaded render
    has none.
    """
    ins = instance
    seam = np.zeros(ins.shape, bool)
    for a, b in ((ins[1:], ins[:-1]), (ins[:, 1:], ins[:, :-1])):
        d = (a != b) & (a > 0) & (b > 0)
        if a.shape[0] != ins.shape[0]:
            seam[1:] |= d
            seam[:-1] |= d
        else:
            seam[:, 1:] |= d
            seam[:, :-1] |= d
    img[seam] *= factor


def _background(
    rng: np.random.Generator, size: tuple[int, int], photos: list[Path]
) -> np.ndarray | None:
    """A random crop of one of ``photos`` resized to ``size`` (BGR), or None."""
    if not photos:
        return None
    import cv2

    img = cv2.imread(str(photos[int(rng.integers(len(photos)))]), cv2.IMREAD_COLOR)
    if img is None:
        return None
    h, w = img.shape[:2]
    s = float(rng.uniform(0.5, 1.0))
    cw, ch = max(8, int(w * s)), max(8, int(h * s))
    x0, y0 = int(rng.integers(0, w - cw + 1)), int(rng.integers(0, h - ch + 1))
    return cv2.resize(img[y0 : y0 + ch, x0 : x0 + cw], size, interpolation=cv2.INTER_AREA)


def render_jenga(
    seed: int,
    index: int,
    size: tuple[int, int] = (640, 480),
    backgrounds: list[Path] | None = None,
    backend: str = "auto",
) -> JengaSample:
    """Render sample ``index`` of the dataset ``seed``.

    Render sample ``index`` of the dataset ``seed`` (each sample has its own random stream,
    so any subset renders the same in any order or process).
    """
    rng = np.random.default_rng([int(seed), int(index), 0x4A454E47])
    blocks = random_tower(rng)
    top = max(b.level for b in blocks) + 1
    height = top * BLOCK[2]
    sc = tower_scene(blocks, rng)
    az = float(rng.uniform(0, 2 * np.pi))
    el = np.deg2rad(float(rng.uniform(0, 40)))
    dist = float(rng.uniform(0.35, 0.75))
    target = np.array([rng.normal(0, 0.01), rng.normal(0, 0.01), rng.uniform(0.2, 0.8) * height])
    eye = target + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    eye[2] = max(eye[2], 0.02)
    add_backdrop(sc, rng, eye, target)
    w, h = size
    # one of six lenses: the lens warp tables are cached per camera, and computing them is a
    # third of a render
    f = float(rng.choice([500.0, 560.0, 620.0])) * w / 640
    k1 = float(rng.choice([-0.08, 0.0]))
    cam = PinholeCamera(
        [[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]], [k1, 0, 0, 0, 0], (w, h)
    )
    pose = look_at(eye, target, roll=float(np.deg2rad(rng.normal(0, 4))))
    res = render(sc, cam, pose, supersample=2, backend=backend)
    img = res.image.astype(np.float32)
    photo = _background(rng, size, backgrounds or [])
    if photo is not None and rng.random() < 0.5:
        far = (res.instance == 0) & (res.depth > dist + 0.1)  # the backdrop, not the table
        img[far] = photo[far]
    add_seams(img, res.instance, float(rng.uniform(0.45, 0.8)))
    image = sensor_effects(img, rng)
    return JengaSample(image, res.depth, res.instance, blocks, cam, pose)
