"""Rendered store and facade scenes with domain randomisation, for detection and segmentation.

Both return a :class:`SceneSample`: the image, depth, an instance image whose ids ``1..K`` are
the sample's annotated ``objects`` (0 elsewhere), and per object its category and truth.

- ``store`` (the ``store`` scenario): a camera in an aisle aimed at a random product
  (:func:`robopercept.sim.products.aisle_view_pose`), the shop's light at 0.2-1.3x, one of
  three lenses; categories are the product classes (colour names). The landmark cylinders share
  the products' colours but are not products: they are background here.
- ``facade`` (the ``facade`` scenario): a house front with a random window grid (1-3 rows of
  2-5 windows, 0.6-2.2 m wide), wall colour and texture, glass tone, light level, and 0-3 drawn
  people (:mod:`robopercept.sim.figures`) in front of it; the camera 3-16 m away, up to
  +-45 deg off the normal, 1-6 m high. Categories ``window`` (the visible glass, people in
  front cut out) and ``person`` (the visible figure).

Per image (both): gain, colour cast, gamma, blur and sensor noise as the Jenga scene's
(:func:`sensor_effects`). The facade's sky is a random gradient, or a random crop of one of
the ``backgrounds`` photos in half the images.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.geometry import SE3
from robopercept.sim.world import Box, Surface, Window, World

__all__ = [
    "SampleObject",
    "SceneSample",
    "facade_categories",
    "render_facade",
    "render_store",
    "sensor_effects",
    "store_categories",
]


@dataclass(frozen=True)
class SampleObject:
    """One annotated object of a sample: its COCO ``category_id`` and truth (JSON-ready)."""

    category_id: int
    truth: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SceneSample:
    """A rendered image with truth.

    BGR ``image (H, W, 3)`` uint8, ``depth (H, W)`` m (inf where nothing), ``instance (H, W)``
    int32 (object ``k`` of ``objects`` is id ``k + 1``, 0 elsewhere; visible pixels only), the
    camera and its pose.
    """

    image: np.ndarray
    depth: np.ndarray
    instance: np.ndarray
    objects: list[SampleObject]
    camera: PinholeCamera
    world_T_camera: SE3


def sensor_effects(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Lighting and sensor randomisation of a float BGR image, returned as uint8.

    Gain 0.55-1.35, a +-15 % colour cast, gamma 0.7-1.4, Gaussian blur (sigma 0.4-1.6 px) in 40 %
    of images and noise of sd 0-6 grey levels.
    """
    import cv2

    gain = float(rng.uniform(0.55, 1.35)) * rng.uniform(0.85, 1.15, 3).astype(np.float32) / 255.0
    img = np.clip(np.asarray(img, dtype=np.float32) * gain, 0, 1)
    img = 255.0 * cv2.pow(img, float(rng.uniform(0.7, 1.4)))
    if rng.random() < 0.4:
        img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.4, 1.6)))
    sd = np.float32(rng.uniform(0, 6))
    img += sd * rng.standard_normal(img.shape, dtype=np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _lens(rng: np.random.Generator, size: tuple[int, int], focals: tuple[float, ...]) -> Any:
    w, h = size
    f = float(rng.choice(focals)) * w / 640
    k1 = float(rng.choice([-0.08, 0.0]))
    return PinholeCamera(
        [[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]], [k1, 0, 0, 0, 0], (w, h)
    )


@lru_cache(maxsize=2)
def _scenario(name: str) -> World:
    from robopercept.sim.world import load_scenario

    return load_scenario(name)


def store_categories() -> list[dict[str, Any]]:
    """COCO categories of the store scene: one per product class, ids from 1."""
    from robopercept.sim.products import product_classes

    return [
        {"id": i + 1, "name": c, "supercategory": "product"}
        for i, c in enumerate(product_classes(_scenario("store")))
    ]


def facade_categories() -> list[dict[str, Any]]:
    """COCO categories of the facade scene: ``window`` (1) and ``person`` (2)."""
    return [
        {"id": 1, "name": "window", "supercategory": "facade"},
        {"id": 2, "name": "person", "supercategory": "person"},
    ]


def render_store(
    seed: int,
    index: int,
    size: tuple[int, int] = (640, 480),
    backgrounds: list[Path] | None = None,
    backend: str = "auto",
) -> SceneSample:
    """Render sample ``index`` of the store dataset ``seed`` (its own random stream).

    ``backgrounds`` is accepted for a common signature; the store has no sky to replace.
    """
    from robopercept.sim.products import (
        aisle_view_pose,
        dimmed,
        product_boxes,
        product_class,
        product_classes,
        product_names,
    )
    from robopercept.sim.render import render, scene_from_world

    rng = np.random.default_rng([int(seed), int(index), 0x53544F52])
    world = _scenario("store")
    boxes = product_boxes(world)
    classes, names = product_classes(world), product_names(world)
    product_of = [i for i, b in enumerate(world.boxes) if b.kind == "product"]
    level = float(rng.uniform(0.2, 1.3))
    scene = scene_from_world(dimmed(world, level))
    cam = _lens(rng, size, (430.0, 500.0, 560.0))
    for _ in range(20):  # re-draw views that show no product
        k = int(rng.integers(len(boxes)))
        pose = aisle_view_pose(world, boxes[k], rng)
        res = render(scene, cam, pose, supersample=2, backend=backend)
        lut = np.zeros(max(res.labels) + 1, np.int32)
        seen = np.bincount(res.instance.ravel(), minlength=len(lut)) > 0
        objects: list[SampleObject] = []
        for lid, name in sorted(res.labels.items()):
            kind, _, i = name.partition(":")
            if kind != "product" or not seen[lid]:
                continue
            p = product_of.index(int(i))
            b = boxes[p]
            objects.append(
                SampleObject(
                    classes.index(product_class(b)) + 1,
                    {
                        "product": p,
                        "name": names[p],
                        "center_m": [round(float(v), 6) for v in b.center],
                        "z0_m": round(float(b.z0), 6),
                        "height_m": round(float(b.height), 6),
                        "lighting": round(level, 6),
                    },
                )
            )
            lut[lid] = len(objects)
        if objects:
            break
    image = sensor_effects(res.image.astype(np.float32), rng)
    return SceneSample(image, res.depth, lut[res.instance], objects, cam, pose)


def _window_grid(rng: np.random.Generator, width: float, height: float) -> tuple[Window, ...]:
    """1-3 rows of 2-5 windows that fit a ``width`` x ``height`` m facade without touching."""
    rows, cols = int(rng.integers(1, 4)), int(rng.integers(2, 6))
    cw, rh = width / cols, height / rows
    out = []
    for r in range(rows):
        wh = float(rng.uniform(0.6, min(1.8, 0.75 * rh)))
        for c in range(cols):
            if rng.random() < 0.1:
                continue  # a blank bay
            ww = float(rng.uniform(0.6, min(2.2, 0.75 * cw)))
            cx = -width / 2 + (c + 0.5) * cw + rng.uniform(-0.1, 0.1) * (cw - ww)
            cy = -height / 2 + (r + 0.5) * rh + rng.uniform(-0.1, 0.1) * (rh - wh)
            out.append(Window(np.array([cx, cy]), np.array([ww, wh])))
    return tuple(out)


def render_facade(
    seed: int,
    index: int,
    size: tuple[int, int] = (640, 480),
    backgrounds: list[Path] | None = None,
    backend: str = "auto",
) -> SceneSample:
    """Render sample ``index`` of the facade dataset ``seed`` (its own random stream)."""
    from robopercept.sim.datasets.jenga import _background, look_at
    from robopercept.sim.figures import composite_people
    from robopercept.sim.render import render, scene_from_world

    rng = np.random.default_rng([int(seed), int(index), 0x46414344])
    base = _scenario("facade")
    t0 = base.targets[0]
    wall = Surface(
        rng.uniform(60, 230, 3),
        str(rng.choice(["brick", "plaster", "concrete", "plain", "tiles"])),
        float(rng.uniform(0.2, 0.6)),
    )
    glass = Surface(rng.uniform(15, 110) * rng.uniform(0.7, 1.2, 3), "plain")
    target = dataclasses.replace(
        t0,
        surface=wall,
        windows=_window_grid(rng, float(t0.size[0]), float(t0.size[1])),
        window_surface=glass,
    )
    Tt = target.world_T_target
    normal, right = Tt.rotation.matrix[:, 2], Tt.rotation.matrix[:, 0]
    people = []
    for _ in range(int(rng.integers(0, 4))):
        at = Tt.translation + rng.uniform(1.0, 4.0) * normal + rng.uniform(-5, 5) * right
        people.append(
            Box(
                at[:2].copy(),
                np.array([0.35, 0.5]),
                float(rng.uniform(1.55, 1.9)),
                0.0,
                Surface(rng.uniform(20, 230, 3), "plain"),
                "person",
            )
        )
    world = dataclasses.replace(
        base,
        targets=[target],
        boxes=[],
        ambient=float(base.ambient * rng.uniform(0.5, 1.2)),
    )
    scene = scene_from_world(world)
    cam = _lens(rng, size, (430.0, 500.0, 560.0))
    dist = float(rng.uniform(3.0, 16.0))
    ang = np.deg2rad(rng.uniform(-45, 45))
    lat = rng.uniform(-0.4, 0.4) * target.size[0]
    aim = Tt.translation + lat * right + rng.uniform(-2.0, 2.0) * np.array([0, 0, 1.0])
    eye = aim + dist * (np.cos(ang) * normal + np.sin(ang) * right)
    eye[2] = float(rng.uniform(1.0, 6.0))
    pose = look_at(eye, aim, roll=float(np.deg2rad(rng.normal(0, 3))))
    res = render(scene, cam, pose, supersample=2, backend=backend)
    img = res.image.astype(np.float32)
    ids = {v: k for k, v in res.labels.items()}
    # the sky (the scenario's far ceiling, which distance shading darkens to black): a vertical
    # gradient from a random horizon tone to a random zenith tone, or a user's photo
    sky = (res.instance == ids["ceiling"]) | (res.instance == 0)
    h = size[1]
    ramp = np.linspace(0.0, 1.0, h, dtype=np.float32)[:, None, None]
    zenith = rng.uniform([150, 90, 40], [250, 200, 160]).astype(np.float32)  # BGR
    horizon = rng.uniform(150, 245, 3).astype(np.float32)
    grad = np.broadcast_to(zenith + (horizon - zenith) * ramp, img.shape)
    img[sky] = grad[sky]
    photo = _background(rng, size, backgrounds or [])
    if photo is not None and rng.random() < 0.5:
        img[sky] = photo[sky]
    # people drawn far to near: each figure's visible mask is its own minus nearer ones
    cam_T_world = pose.inverse()
    order = sorted(
        range(len(people)),
        key=lambda i: -float(cam_T_world.act(np.r_[people[i].center, 0.9][None])[0, 2]),
    )
    own = []
    for i in order:
        _, _, m = composite_people(res.image, res.depth, [people[i]], cam, pose)
        own.append(m)
    image_u8, _, covered = composite_people(
        np.clip(np.rint(img), 0, 255).astype(np.uint8), res.depth, people, cam, pose
    )
    instance = np.zeros(res.instance.shape, np.int32)
    objects: list[SampleObject] = []
    for j, win in enumerate(target.windows):
        m = (res.instance == ids[f"window:0:{j}"]) & ~covered
        if m.any():
            objects.append(
                SampleObject(
                    1,
                    {
                        "window": j,
                        "size_m": [round(float(v), 6) for v in win.size],
                        "area_m2": round(win.area, 6),
                        "center_m": [round(float(v), 6) for v in win.center],
                    },
                )
            )
            instance[m] = len(objects)
    nearer = np.zeros(instance.shape, bool)
    for i, m in zip(order[::-1], own[::-1], strict=True):
        vis = m & ~nearer
        nearer |= m
        if vis.any():
            b = people[i]
            objects.append(
                SampleObject(
                    2,
                    {
                        "person": i,
                        "height_m": round(float(b.height), 6),
                        "feet_m": [round(float(v), 6) for v in b.center],
                    },
                )
            )
            instance[vis] = len(objects)
    image = sensor_effects(image_u8.astype(np.float32), rng)
    return SceneSample(image, res.depth, instance, objects, cam, pose)
