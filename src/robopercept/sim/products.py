"""The store's products for recognition: names, lighting levels, rendered views with truth.

Views are rendered from the aisles with per-pixel truth (which product, which class, what to
ignore).

A view's truth is the renderer's instance image: every visible pixel of a product carries its
product index, so the boxes, masks and 3-D positions a detector should find are exact. The
landmark cylinders share the products' colours but are not products; they are returned as
ignore regions (a detection on one is neither a true nor a false positive).
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3, SO3
from robopercept.sim.render import render, scene_from_world
from robopercept.sim.run import ROBOT_T_OPTICAL
from robopercept.sim.world import Box, Light, World

__all__ = [
    "COLOURS",
    "LIGHTING_LEVELS",
    "ProductTruth",
    "ProductView",
    "aisle_camera_pose",
    "aisle_view_pose",
    "dimmed",
    "front_face_centre_truth",
    "front_normal",
    "product_boxes",
    "product_class",
    "product_classes",
    "product_names",
    "product_views",
]

#: product colour names and their nominal RGB (the ``store`` scenario's products)
COLOURS: dict[str, tuple[int, int, int]] = {
    "red": (220, 30, 30),
    "green": (30, 160, 40),
    "blue": (30, 60, 220),
    "yellow": (240, 200, 20),
    "orange": (240, 120, 20),
    "purple": (150, 40, 200),
    "cyan": (20, 190, 190),
}

#: multipliers of the world's lights for the recognition tests: as built, two dimmer shop
#: states and the darkest (a fifth of the light: products' brightest channel ~40 of 255)
LIGHTING_LEVELS: tuple[float, ...] = (1.0, 0.6, 0.35, 0.2)


def product_boxes(world: World) -> list[Box]:
    """The world's ``kind: product`` boxes, in file order."""
    return [b for b in world.boxes if b.kind == "product"]


def _colour_name(color: np.ndarray) -> str:
    c = np.asarray(color, float)
    return min(COLOURS, key=lambda k: float(np.sum((np.array(COLOURS[k]) - c) ** 2)))


def product_class(box: Box) -> str:
    """The product's class: the name of its nearest colour in :data:`COLOURS`."""
    return _colour_name(box.surface.color)


def product_names(world: World) -> list[str]:
    """Names of the world's products.

    Colour, numbered when a colour repeats (``red``, ``red-2``).
    """
    names, seen = [], {}
    for b in product_boxes(world):
        name = _colour_name(b.surface.color)
        seen[name] = seen.get(name, 0) + 1
        names.append(name if seen[name] == 1 else f"{name}-{seen[name]}")
    return names


def front_normal(world: World, box: Box) -> np.ndarray:
    """Outward unit normal ``(2,)`` of the product's face towards the aisle.

    Along the product's short axis, away from the nearest shelf.
    """
    shelves = [b for b in world.boxes if b.kind != "product"]
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    axis = np.array([-s, c])
    if not shelves:
        return axis
    shelf = min(shelves, key=lambda b: float(np.linalg.norm(b.center - box.center)))
    return axis if axis @ (box.center - shelf.center) > 0 else -axis


def front_face_centre_truth(world: World, box: Box) -> np.ndarray:
    """Centre ``(2,)`` (x, y m) of the product's face towards the aisle."""
    return box.center + front_normal(world, box) * (box.size[1] / 2)


def product_classes(world: World) -> list[str]:
    """The distinct product classes (colour names) of the world, in first-seen order."""
    out: list[str] = []
    for b in product_boxes(world):
        n = _colour_name(b.surface.color)
        if n not in out:
            out.append(n)
    return out


def dimmed(world: World, level: float) -> World:
    """A copy of ``world`` with every light (and the ambient level) multiplied by ``level``."""
    if not np.isfinite(level) or level <= 0:
        raise InvalidInputError(f"level: expected a positive lighting multiplier, got {level!r}")
    return dataclasses.replace(
        world,
        lights=[Light(li.region.copy(), li.level * level) for li in world.lights],
        ambient=world.ambient * level,
    )


def aisle_camera_pose(
    x: float, y: float, yaw: float, height: float = 1.0, pitch: float = 0.35
) -> SE3:
    """``world_T_camera`` (optical frame) of a camera in the aisle.

    The camera stands at ``(x, y, height)`` m looking along ``yaw`` rad, tilted down by
    ``pitch`` rad.
    """
    return SE3(
        SO3.exp([0.0, 0.0, yaw]) @ SO3.exp([0.0, pitch, 0.0]) @ ROBOT_T_OPTICAL, [x, y, height]
    )


def aisle_view_pose(
    world: World,
    box: Box,
    rng: np.random.Generator,
    aisles: list[tuple[float, float, float]] | None = None,
) -> SE3:
    """A random ``world_T_camera`` in the aisle in front of ``box``, aimed at it.

    The camera stands in that product's aisle within 0.3 m of its centre line and 3 m along
    it, 0.8-1.1 m high, heading at the product +-0.35 rad and tilted towards it +-0.15 rad.
    """
    aisles = aisles if aisles is not None else _aisles(world)
    ahead = front_face_centre_truth(world, box) + 0.5 * front_normal(world, box)
    y, x0, x1 = min(aisles, key=lambda a: abs(a[0] - ahead[1]))
    x = float(np.clip(box.center[0] + rng.uniform(-3.0, 3.0), x0, x1))
    yy = y + rng.uniform(-0.3, 0.3)
    h = rng.uniform(0.8, 1.1)
    d = box.center - [x, yy]
    yaw = np.arctan2(d[1], d[0]) + rng.uniform(-0.35, 0.35)
    pitch = np.clip(np.arctan2(h - 0.25, np.linalg.norm(d)) + rng.uniform(-0.15, 0.15), 0.1, 0.9)
    return aisle_camera_pose(x, yy, yaw, h, pitch)


@dataclass(frozen=True)
class ProductView:
    """One rendered view with its per-pixel truth.

    ``image (H, W, 3)`` uint8 BGR, ``product (H, W)`` int32 (product index + 1, 0 elsewhere),
    ``ignore (H, W)`` bool (landmark cylinders), ``depth (H, W)`` m, the camera, its pose, and the
    lighting multiplier.
    """

    image: np.ndarray
    product: np.ndarray
    ignore: np.ndarray
    depth: np.ndarray
    camera: PinholeCamera
    world_T_camera: SE3
    lighting: float

    def class_map(self, world: World, classes: Sequence[str]) -> np.ndarray:
        """``(H, W)`` int label per pixel: 0 background, ``k + 1`` for ``classes[k]``."""
        lut = np.zeros(len(product_boxes(world)) + 1, np.int64)
        for i, b in enumerate(product_boxes(world)):
            lut[i + 1] = list(classes).index(_colour_name(b.surface.color)) + 1
        return lut[self.product]

    def truth(
        self, world: World, classes: Sequence[str], min_area: int = 150, min_side: int = 12
    ) -> ProductTruth:
        """Ground-truth boxes of this view.

        Each visible product's tight box (``ignore`` when it shows fewer than ``min_area`` px or
        its box is narrower than ``min_side`` px: a sliver, usually cut by the image border,
        that a 5 px blur and a 3 px opening cannot resolve) and each landmark region (always
        ``ignore``, class -1).
        """
        import cv2

        cls_of = [list(classes).index(_colour_name(b.surface.color)) for b in product_boxes(world)]
        boxes, cls, prod, ign, full = [], [], [], [], []
        h, w = self.product.shape
        for p in np.unique(self.product[self.product > 0]):
            ys, xs = np.nonzero(self.product == p)
            b = [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
            boxes.append(b)
            cls.append(cls_of[p - 1])
            prod.append(p - 1)
            ign.append(len(xs) < min_area or min(b[2] - b[0], b[3] - b[1]) < min_side)
            full.append(b[0] > 0 and b[1] > 0 and b[2] < w and b[3] < h)
        n, _, st, _ = cv2.connectedComponentsWithStats(self.ignore.astype(np.uint8))
        for i in range(1, n):
            x, y, bw, bh, _ = st[i]
            boxes.append([x, y, x + bw, y + bh])
            cls.append(-1)
            prod.append(-1)
            ign.append(True)
            full.append(False)
        return ProductTruth(
            np.array(boxes, np.float64).reshape(-1, 4),
            np.array(cls, np.int64),
            np.array(prod, np.int64),
            np.array(ign, bool),
            np.array(full, bool),
        )


@dataclass(frozen=True)
class ProductTruth:
    """Truth boxes ``xyxy (M, 4)`` px with their class index (-1.

    Not a product), product index (-1), ``ignore`` and ``inside`` (the box does not touch the
    image border) flags.
    """

    xyxy: np.ndarray
    class_id: np.ndarray
    product: np.ndarray
    ignore: np.ndarray
    inside: np.ndarray


def _aisles(world: World) -> list[tuple[float, float, float]]:
    """``(y, x0, x1)`` of each corridor between product shelves.

    The free band between every product's front face and the facing shelf.
    """
    shelves = [b for b in world.boxes if b.kind != "product"]
    if not shelves:
        raise InvalidInputError(f"world {world.name!r}: no shelves to look at products on")
    ys = sorted({round(float(b.center[1]), 3) for b in shelves})
    x0 = min(float(b.center[0] - b.size[0] / 2) for b in shelves)
    x1 = max(float(b.center[0] + b.size[0] / 2) for b in shelves)
    return [((a + b) / 2, x0, x1) for a, b in itertools.pairwise(ys)]


def product_views(
    world: World,
    n: int,
    *,
    lighting: Sequence[float] = LIGHTING_LEVELS,
    camera: PinholeCamera | None = None,
    seed: int = 0,
    noise_std: float = 2.0,
    min_product_px: int = 1,
) -> list[ProductView]:
    """``n`` views per lighting level from random poses in the aisles between shelves.

    Each view aims at one product in turn (so every product is seen about equally) from
    :func:`aisle_view_pose`.
    Views showing fewer than ``min_product_px`` product pixels are re-drawn. The same poses are
    used at every lighting level (so levels differ only in light).
    """
    if n < 1:
        raise InvalidInputError(f"n: expected >= 1 view per lighting level, got {n}")
    if not product_boxes(world):
        raise InvalidInputError(f"world {world.name!r} has no 'kind: product' boxes")
    cam = camera or PinholeCamera(
        [[260.0, 0, 160.0], [0, 260.0, 120.0], [0, 0, 1]], size=(320, 240)
    )
    rng = np.random.default_rng(seed)
    aisles = _aisles(world)
    scenes = {lv: scene_from_world(dimmed(world, lv)) for lv in lighting}
    base = scene_from_world(world)
    order = [i for i, b in enumerate(world.boxes) if b.kind == "product"]
    index = {}
    for k, name in base.labels.items():
        kind, _, i = name.partition(":")
        if kind == "product":
            index[k] = order.index(int(i)) + 1
    landmark_ids = [k for k, name in base.labels.items() if name.startswith("landmark:")]
    lut_size = max(base.labels) + 1
    prod_lut = np.zeros(lut_size, np.int32)
    for k, v in index.items():
        prod_lut[k] = v
    ign_lut = np.zeros(lut_size, bool)
    ign_lut[landmark_ids] = True
    out: list[ProductView] = []
    poses = []
    boxes = product_boxes(world)
    while len(poses) < n:
        box = boxes[len(poses) % len(boxes)]  # every product in turn is the one aimed at
        T = aisle_view_pose(world, box, rng, aisles)
        first = render(base, cam, T)
        if np.count_nonzero(prod_lut[first.instance]) >= min_product_px:
            poses.append(T)
    for lv in lighting:
        for T in poses:
            r = render(scenes[lv], cam, T, noise_std=noise_std, rng=rng)
            out.append(
                ProductView(
                    r.image, prod_lut[r.instance], ign_lut[r.instance], r.depth, cam, T, float(lv)
                )
            )
    return out
