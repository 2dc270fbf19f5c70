"""Rendered approach sequences of an eye-in-hand camera to a Jenga block, with truth.

A random tower (:func:`~robopercept.sim.datasets.jenga.random_tower`) on a random table in
front of a random wall; a target block of a middle level that is neither pushed nor missing;
the camera starts 0.30-0.45 m from the target's end face (up to 35 deg off its axis in
azimuth, 5-30 deg above it, +-10 deg of roll) and moves on an eased straight line to the
pre-push pose :func:`~robopercept.pose.servo.pre_push_pose` (``standoff`` in front of the end
face, looking along the block), with a small hand-held wobble. Per sequence one lens (focal
500-620 px at 640 px, k1 -0.08 or 0); per frame sensor noise (sd 1.5-4), blur (sigma 0-1.2 px)
and a lighting gain that drifts over the sequence (0.7-1.25, plus a step in a third of the
sequences). ``occlusion=(first, count)`` puts a plate between the camera and the target for
``count`` frames from ``first`` (its frames are flagged in ``occluded``).

Frames render lazily (:meth:`ApproachSequence.image`), so a sequence is cheap to describe and
any frame renders the same in any order or process. ``backend="auto"`` (the default) renders
on the GL path where an EGL context exists (numpy: 174 ms a frame; five tracked 30-frame
sequences took 12-14 s instead of ~37 s), else with numpy;
the two agree to a grey level (``tests/sim/test_render.py``), and the tracker's scores over the
20 test sequences agree to ~0.05 mm / 0.05 deg (median) between them.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3
from robopercept.io.cao import CaoModel
from robopercept.sim.datasets.jenga import (
    BLOCK,
    JengaBlock,
    add_backdrop,
    add_seams,
    look_at,
    random_tower,
    tower_scene,
)
from robopercept.sim.datasets.scenes import _lens
from robopercept.sim.render import Material, Scene, render

__all__ = ["ApproachSequence", "approach_sequence"]

Key = tuple[int, int]


@dataclass(frozen=True)
class ApproachSequence:
    """An approach to a target block: the tower, the camera path and the truth.

    ``world_T_camera`` per frame; ``occluded (frames,)`` bool, True where the plate hides the
    target; ``goal`` the pre-push ``world_T_camera`` (the last frame's pose).
    """

    seed: int
    camera: PinholeCamera
    blocks: list[JengaBlock]
    target: Key
    world_T_camera: list[SE3]
    goal: SE3
    occluded: np.ndarray
    _scene: Scene
    _plate: int
    _gain: np.ndarray
    _blur: np.ndarray
    _noise: float
    _seam: float

    def __len__(self) -> int:
        return len(self.world_T_camera)

    @cached_property
    def world_T_block(self) -> dict[Key, SE3]:
        """Every present block's pose by ``(level, slot)``."""
        return {(b.level, b.slot): b.world_T_block for b in self.blocks}

    @property
    def world_T_target(self) -> SE3:
        """The target block's pose (x along its length)."""
        return self.world_T_block[self.target]

    def camera_T_target(self, k: int) -> SE3:
        """The truth pose of the target in frame ``k``'s camera."""
        return self.world_T_camera[k].inverse() @ self.world_T_target

    def model(self, levels: int | None = 3) -> CaoModel:
        """The tracked model in the target's frame.

        Every block within ``levels`` levels of the target (None: the target and its
        neighbourhood, the thesis's model).
        """
        from robopercept.pose.jenga import section_model, target_model

        if levels is None:
            return target_model(self.world_T_block, self.target, BLOCK)
        return section_model(self.world_T_block, self.target, levels, BLOCK)

    def occluders(self, levels: int | None = 3, margin: int = 2) -> CaoModel:
        """The blocks up to ``margin`` levels beyond :meth:`model` ``(levels)``, target frame."""
        from robopercept.pose.jenga import context_model

        inner = 1 if levels is None else levels
        return context_model(
            self.world_T_block,
            self.target,
            inner + margin,
            None if levels is None else levels,
            BLOCK,
        )

    def image(self, k: int, backend: str = "auto") -> np.ndarray:
        """Frame ``k`` as a BGR ``(H, W, 3)`` uint8 image."""
        if not 0 <= k < len(self):
            raise InvalidInputError(f"frame {k}: the sequence has {len(self)} frames")
        return self.render_at(
            self.world_T_camera[k],
            key=k,
            gain=float(self._gain[k]),
            blur=float(self._blur[k]),
            occluded=bool(self.occluded[k]),
            backend=backend,
        )

    def render_at(
        self,
        world_T_camera: SE3,
        key: int = 0,
        gain: float = 1.0,
        blur: float = 0.0,
        occluded: bool = False,
        backend: str = "auto",
    ) -> np.ndarray:
        """The scene from any camera pose (a closed loop's camera), BGR uint8.

        ``key`` seeds the sensor noise; ``gain`` scales the light; ``blur`` is a Gaussian
        sigma in px (none below 0.3); ``occluded`` puts the plate in front of the target.
        """
        import cv2

        rng = np.random.default_rng([self.seed, int(key), 0x41505052])
        sc = self._scene
        pose = world_T_camera
        if occluded:
            sc = copy.copy(sc)
            for name in ("vertices", "faces", "uv", "face_material", "face_instance"):
                setattr(sc, name, list(getattr(sc, name)))
            # a 7 x 7 cm plate 40 % of the way from the camera to the target, facing it
            d = 0.4 * float(np.linalg.norm(self.world_T_target.translation - pose.translation))
            h = 0.035
            c = np.array([[-h, -h, d], [h, -h, d], [h, h, d], [-h, h, d]])
            uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) * 0.07
            sc.add_quad(pose.act(c), uv, self._plate, 0)
        res = render(sc, self.camera, pose, supersample=1, backend=backend)
        img = res.image.astype(np.float32)
        add_seams(img, res.instance, self._seam)
        img *= gain
        if blur > 0.3:
            img = cv2.GaussianBlur(img, (0, 0), blur)
        img += rng.normal(0, self._noise, img.shape).astype(np.float32)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    def labels(self, k: int, backend: str = "auto") -> np.ndarray:
        """Frame ``k``'s instance image ``(H, W)`` int32: block ``i`` of ``blocks`` is ``i + 1``."""
        if not 0 <= k < len(self):
            raise InvalidInputError(f"frame {k}: the sequence has {len(self)} frames")
        res = render(
            self._scene, self.camera, self.world_T_camera[k], supersample=1, backend=backend
        )
        return res.instance

    def images(self, backend: str = "auto") -> Iterator[np.ndarray]:
        """Every frame in order."""
        for k in range(len(self)):
            yield self.image(k, backend)


def _pick_target(blocks: list[JengaBlock], rng: np.random.Generator) -> Key:
    top = max(b.level for b in blocks)
    keys = {(b.level, b.slot) for b in blocks}
    ok = [
        (b.level, b.slot)
        for b in blocks
        if 2 <= b.level <= top - 2 and b.push == 0.0 and all((b.level, s) in keys for s in range(3))
    ]
    if not ok:
        ok = [(b.level, b.slot) for b in blocks if 1 <= b.level <= top - 1 and b.push == 0.0]
    return ok[int(rng.integers(len(ok)))]


def approach_sequence(
    seed: int,
    frames: int = 40,
    size: tuple[int, int] = (640, 480),
    standoff: float = 0.12,
    occlusion: tuple[int, int] | None = None,
) -> ApproachSequence:
    """The approach sequence ``seed`` (see the module docstring for the distributions).

    Parameters
    ----------
    seed : int
        Selects the tower, the target, the path, the lens and the sensor effects.
    frames : int
        Number of frames (>= 2); the last one is at the pre-push pose.
    size : tuple of int
        Image ``(width, height)`` px.
    standoff : float
        Distance of the pre-push pose from the target's end face, m.
    occlusion : tuple of int, optional
        ``(first, count)``: frames in which a plate hides the target.
    """
    from robopercept.pose.servo import pre_push_pose

    if frames < 2:
        raise InvalidInputError(f"frames: expected >= 2, got {frames}")
    rng = np.random.default_rng([int(seed), 0x4A415050])
    blocks = random_tower(rng, levels=(10, 18))
    target = _pick_target(blocks, rng)
    sc = tower_scene(blocks, rng)
    w_T_t = {(b.level, b.slot): b.world_T_block for b in blocks}[target]
    end = int(rng.choice([-1, 1]))
    goal = pre_push_pose(w_T_t, standoff=standoff, end=end, length=BLOCK[0])
    axis = w_T_t.rotation.matrix[:, 0] * end
    face = w_T_t.translation + axis * BLOCK[0] / 2
    az0 = float(np.arctan2(axis[1], axis[0]))
    az = az0 + np.deg2rad(rng.uniform(-35, 35))
    el = np.deg2rad(rng.uniform(5, 30))
    dist = float(rng.uniform(0.30, 0.45))
    start = face + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    add_backdrop(sc, rng, start, face)
    plate = sc.material(Material(tuple(float(c) for c in rng.uniform(30, 200, 3)), "plain", 0.5))
    cam = _lens(rng, size, (500.0, 560.0, 620.0))
    # eased straight line from the start to the goal; the looked-at point moves from a point
    # 2-4 cm off the face to the face; roll and wobble fade out at the goal
    look0 = face + rng.normal(0, 0.015, 3)
    roll0 = float(np.deg2rad(rng.uniform(-10, 10)))
    wob = rng.normal(0, 0.004, (2, 3))
    phase = rng.uniform(0, 2 * np.pi, 2)
    s = np.linspace(0.0, 1.0, frames)
    e = s * s * (3 - 2 * s)
    poses = []
    for k, (sk, ek) in enumerate(zip(s, e, strict=True)):
        eye = (1 - ek) * start + ek * goal.translation
        eye = eye + (1 - ek) * (
            wob[0] * np.sin(5 * sk + phase[0]) + wob[1] * np.sin(9 * sk + phase[1])
        )
        look = (1 - ek) * look0 + ek * face
        pose = look_at(eye, look, roll=(1 - ek) * roll0)
        poses.append(goal if k == frames - 1 else pose)
    occluded = np.zeros(frames, bool)
    if occlusion is not None:
        a, n = (int(v) for v in occlusion)
        if a < 0 or n < 1 or a + n > frames:
            raise InvalidInputError(
                f"occlusion: expected (first, count) within {frames} frames, got {occlusion}"
            )
        occluded[a : a + n] = True
    gain = 0.7 + 0.55 * (
        0.5 + 0.5 * np.sin(2 * np.pi * rng.uniform(0.3, 1.0) * s + rng.uniform(0, 6.3))
    )
    if rng.random() < 1 / 3:
        gain[frames // 2 :] *= float(rng.uniform(0.8, 1.2))
    blur = rng.uniform(0, 1.2, frames)
    return ApproachSequence(
        int(seed),
        cam,
        blocks,
        target,
        poses,
        goal,
        occluded,
        sc,
        plate,
        gain,
        blur,
        float(rng.uniform(1.5, 4.0)),
        float(rng.uniform(0.45, 0.8)),
    )
