"""A camera fly-through of a world with ground truth: the visual-localization simulation.

A robot (or a hand-held camera at a fixed height) follows the world's waypoints; a pinhole
camera looks forward from ``camera_height`` m and every frame is rendered. The truth holds the
camera's planar pose per frame, the 3-D centres of the world's landmark cylinders (the objects
the colour-blob detector sees) and, per rendered pixel, which object it shows; the odometry is
the noisy increments between true poses (the alpha model).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopercept.calib.synthetic import default_camera
from robopercept.camera import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.core.rng import make_rng
from robopercept.geometry import SE3, SO3
from robopercept.sim.render import RenderResult, Scene, render, scene_from_world
from robopercept.sim.robot import drive_waypoints, noisy_odometry
from robopercept.sim.run import ROBOT_T_OPTICAL
from robopercept.sim.world import World, load_scenario
from robopercept.slam.sightings import SightingCollector
from robopercept.slam.visual_log import VisualLog
from robopercept.types import Landmarks

__all__ = ["PALETTE", "Flythrough", "make_flythrough", "object_ids", "scaled_camera", "with_posts"]


def scaled_camera(camera: PinholeCamera, scale: float) -> PinholeCamera:
    """``camera`` with its image (and focal lengths, principal point) scaled by ``scale``."""
    K = camera.K.copy()
    K[:2] *= scale
    K[:2, 2] = (camera.K[:2, 2] + 0.5) * scale - 0.5
    w, h = camera.size
    return PinholeCamera(K, camera.dist, (round(w * scale), round(h * scale)), name=camera.name)


@dataclass
class Flythrough:
    """A simulated camera run with its truth.

    A simulated camera run: ``stamp (T,)`` s, true planar poses ``truth (T, 3)`` of the robot
    carrying the camera at ``robot_T_camera``, noisy odometry increments ``odometry (T-1, 3)``
    (rot1, trans, rot2) and the true 3-D landmark centres ``landmarks`` (ids of the world's
    cylinders, ``data["height"]`` m). :meth:`frames` renders the images.
    """

    world: World
    camera: PinholeCamera
    robot_T_camera: SE3
    stamp: np.ndarray
    truth: np.ndarray
    odometry: np.ndarray
    landmarks: Landmarks
    seed: int
    alpha: tuple[float, float, float, float] = (0.02, 0.004, 0.01, 0.004)
    noise_std: float = 1.5
    _scene: Scene | None = None

    @property
    def steps(self) -> int:
        """Number of frames ``T``."""
        return len(self.stamp)

    @property
    def path_length(self) -> float:
        """Length of the true path, m."""
        return float(np.sum(np.hypot(*np.diff(self.truth[:, :2], axis=0).T)))

    def camera_pose(self, k: int) -> SE3:
        """World pose of the camera's optical frame at frame ``k``."""
        x, y, th = self.truth[k]
        return SE3(SO3.exp([0.0, 0.0, th]), [x, y, 0.0]) @ self.robot_T_camera

    def frames(self) -> Iterator[tuple[int, RenderResult]]:
        """Render every frame (``(k, RenderResult)``; image noise from the seed)."""
        if self._scene is None:
            self._scene = scene_from_world(self.world)
        rng = make_rng(self.seed + 7919)
        for k in range(self.steps):
            yield (
                k,
                render(
                    self._scene,
                    self.camera,
                    self.camera_pose(k),
                    supersample=1,
                    noise_std=self.noise_std,
                    rng=rng,
                ),
            )

    def write(self, out: str | Path) -> dict[str, Path]:
        """Write the run as files.

        Write the run as a user's recording would look: ``images/frame_NNNNN.png``,
        ``camera.yaml``, ``odometry.csv`` (t, rot1, trans, rot2 per frame after the first),
        ``groundtruth.tum`` (the camera body frame) and ``landmarks.csv`` (true centres).
        """
        import cv2

        from robopercept.camera import save_camera
        from robopercept.core.atomic import atomic_write_bytes, atomic_write_text
        from robopercept.io.tum import write_tum
        from robopercept.types import Trajectory

        out = Path(out)
        files: dict[str, Path] = {}
        for k, res in self.frames():
            _, buf = cv2.imencode(".png", res.image)
            files[f"frame{k}"] = atomic_write_bytes(
                out / "images" / f"frame_{k:05d}.png", buf.tobytes()
            )
        files["camera"] = save_camera(self.camera, out / "camera.yaml")
        rows = ["t,rot1,trans,rot2"] + [
            f"{t:.6f},{u[0]:.9f},{u[1]:.9f},{u[2]:.9f}"
            for t, u in zip(self.stamp[1:], self.odometry, strict=True)
        ]
        files["odometry"] = atomic_write_text(out / "odometry.csv", "\n".join(rows) + "\n")
        files["groundtruth"] = write_tum(
            out / "groundtruth.tum", Trajectory(self.stamp, self.truth)
        )
        lm = self.landmarks
        lines = ["id,x,y,z"] + [
            f"{int(i)},{p[0]:.4f},{p[1]:.4f},{p[2]:.4f}"
            for i, p in zip(lm.ids, lm.xyz, strict=True)
        ]  # type: ignore[arg-type]
        files["landmarks"] = atomic_write_text(out / "landmarks.csv", "\n".join(lines) + "\n")
        return files

    def visual_log(
        self,
        *,
        miss_rate: float = 0.0,
        switch_rate: float = 0.0,
        aspect: tuple[float, float] | None = (6.0, 9.0),
        progress: Callable[[int, int], None] | None = None,
    ) -> tuple[VisualLog, SightingCollector]:
        """Render, detect and track every frame into a visual log.

        Render every frame, detect the colour posts (:class:`ColorBlobDetector`, class =
        hue bin, boxes of the posts' shape ``aspect``), track them and return the
        :class:`VisualLog` with truth, and the collector (its ``injected`` faults).
        """
        from robopercept.detect.colorblobs import ColorBlobDetector

        s = self.camera.size[0] / 640.0
        det = ColorBlobDetector(min_area=max(int(60 * s * s), 8))
        col = SightingCollector(
            det,
            self.camera.size,
            frame_rate=1.0 / float(np.median(np.diff(self.stamp))),
            class_key="hue_bin",
            aspect=aspect,
            miss_rate=miss_rate,
            switch_rate=switch_rate,
            rng=make_rng(self.seed + 31337) if miss_rate or switch_rate else None,
        )
        for k, res in self.frames():
            d = det(res.image)
            col.add(k, res.image, extra=object_ids(res, d.xyxy), detections=d)
            if progress:
                progress(k + 1, self.steps)
        a = col.arrays()
        log = VisualLog(
            f"{self.world.name} fly-through (seed {self.seed})",
            self.stamp,
            self.odometry,
            self.truth[0],
            a["step"],
            a["track"],
            a["cls"],
            a["uv"],
            self.camera,
            self.robot_T_camera,
            box_height=a["box_height"],
            true_id=a["extra"],
            truth_poses=self.truth,
            truth_landmarks=self.landmarks,
            meta={"odometry_alpha": self.alpha},
        )
        return log, col


def object_ids(result: RenderResult, boxes: np.ndarray) -> np.ndarray:
    """Name the object each box shows.

    The world landmark id each box ``(N, 4)`` mostly shows in a rendered frame (-1 when
    most of the box's pixels show something else: a false positive).
    """
    lid = {k: int(v.split(":")[1]) for k, v in result.labels.items() if v.startswith("landmark:")}
    out = np.full(len(boxes), -1, dtype=np.int64)
    for n, (x1, y1, x2, y2) in enumerate(np.round(boxes).astype(int)):
        patch = result.instance[max(y1, 0) : y2, max(x1, 0) : x2]
        if patch.size == 0:
            continue
        vals, counts = np.unique(patch, return_counts=True)
        best = vals[np.argmax(counts)]
        if int(best) in lid and counts.max() >= 0.3 * patch.size:
            out[n] = lid[int(best)]
    return out


#: twelve hues 30 deg apart, one per hue bin of the colour blob detector (S 0.85, V 0.9)
PALETTE = np.array(
    [
        [230, 34, 34],
        [230, 132, 34],
        [230, 230, 34],
        [132, 230, 34],
        [34, 230, 34],
        [34, 230, 132],
        [34, 230, 230],
        [34, 132, 230],
        [34, 34, 230],
        [132, 34, 230],
        [230, 34, 230],
        [230, 34, 132],
    ],
    dtype=float,
)


def _crosses(segs: np.ndarray, p: np.ndarray, q: np.ndarray) -> bool:
    """Whether the segment ``p``-``q`` crosses any of ``segs (S, 4)``."""
    a, b = segs[:, :2], segs[:, 2:]

    def orient(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        return np.sign(
            (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1])
            - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])
        )

    o1, o2 = orient(p, q, a), orient(p, q, b)
    o3, o4 = orient(a, b, p), orient(a, b, q)
    return bool(np.any((o1 != o2) & (o3 != o4)))


def with_posts(
    world: World,
    n: int,
    rng: np.random.Generator,
    path: np.ndarray,
    *,
    offset: tuple[float, float] = (0.5, 3.0),
    spacing: float = 0.4,
    radius: float = 0.1,
    height: float = 1.5,
) -> World:
    """Add coloured landmark posts along a path.

    ``world`` with ``n`` more landmark cylinders (colours from :data:`PALETTE`), each
    ``offset`` m to the side of a random point of ``path (K, 2)``, in free space with
    ``spacing`` m of clearance to walls, boxes and other landmarks and at least ``offset[0]``
    from every stretch of the path.
    """
    loop = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    seg = np.diff(loop, axis=0)
    seglen = np.hypot(seg[:, 0], seg[:, 1])
    keep = seglen > 1e-9
    a, seg, seglen = loop[:-1][keep], seg[keep], seglen[keep]
    cum = np.concatenate([[0.0], np.cumsum(seglen)])
    xy = [np.asarray(world.landmarks.xy).reshape(-1, 2)]
    ext = world.extent()
    segs = world.obstacles()[0]
    lo, hi = ext[:, 0], ext[:, 1]
    placed: list[np.ndarray] = []
    for _ in range(200 * max(n, 1)):
        if len(placed) == n:
            break
        s = rng.uniform(0.0, cum[-1])
        i = min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1)
        d = seg[i] / seglen[i]
        side = rng.choice([-1.0, 1.0]) * rng.uniform(*offset)
        p = a[i] + d * (s - cum[i]) + side * np.array([-d[1], d[0]])
        if np.any(p < lo + spacing) or np.any(p > hi - spacing):
            continue
        if float(world.clearance(p[None])[0]) < spacing:
            continue
        if _crosses(segs, a[i] + d * (s - cum[i]), p):
            continue  # behind a wall or box as seen from the path
        ap = p - a
        t = np.clip(np.einsum("ij,ij->i", ap, seg) / seglen**2, 0.0, 1.0)
        if np.min(np.hypot(*(ap - t[:, None] * seg).T)) < offset[0]:
            continue  # too close to another stretch of the path
        others = np.vstack(xy + placed) if placed or len(xy[0]) else np.zeros((0, 2))
        if len(others) and np.min(np.hypot(*(others - p).T)) < spacing:
            continue
        placed.append(p)
    if len(placed) < n:
        raise InvalidInputError(f"{world.name}: room for only {len(placed)} of {n} posts")
    P = np.array(placed).reshape(-1, 2)
    start = int(world.landmarks.ids.max()) + 1 if len(world.landmarks) else 1
    ids = np.concatenate([world.landmarks.ids, np.arange(start, start + n)])
    return dataclasses.replace(
        world,
        landmarks=Landmarks(ids, xy=np.vstack([xy[0], P])),
        landmark_radius=np.concatenate([world.landmark_radius, np.full(n, radius)]),
        landmark_height=np.concatenate([world.landmark_height, np.full(n, height)]),
        landmark_color=np.vstack(
            [
                np.asarray(world.landmark_color).reshape(-1, 3),
                PALETTE[rng.integers(0, len(PALETTE), n)],
            ]
        ),
    )


def make_flythrough(
    world: str | World = "office",
    *,
    seed: int = 0,
    length: float = 30.0,
    rate: float = 5.0,
    camera: PinholeCamera | None = None,
    camera_height: float = 0.75,
    alpha: tuple[float, float, float, float] = (0.02, 0.004, 0.01, 0.004),
    command_noise: tuple[float, float] = (0.02, 0.02),
    posts: int = 40,
) -> Flythrough:
    """Drive ``world``'s waypoints until ``length`` m of path, at ``rate`` frames per second.

    ``camera`` defaults to the embedded 640x480 camera; ``alpha`` is the odometry noise
    (Thrun et al.'s alpha1..4, variances per unit²). ``posts`` coloured landmark cylinders are
    added along the path (:func:`with_posts`, placed from the seed) to the world's own.
    """
    w = load_scenario(world) if isinstance(world, str) else world
    if w.robot is None:
        raise InvalidInputError(f"{w.name}: a fly-through needs a world with robot waypoints")
    if not length > 0 or not rate > 0:
        raise InvalidInputError(f"length and rate: expected > 0, got {length}, {rate}")
    rng = make_rng(seed)
    steps = int(np.ceil(2.5 * length / w.robot.speed * rate)) + 2
    drive = drive_waypoints(w.robot, steps, rate, command_noise=command_noise, rng=rng)
    dist = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(drive.poses[:, :2], axis=0).T))])
    T = int(np.searchsorted(dist, length)) + 1
    if len(dist) < T:
        raise InvalidInputError(f"{w.name}: the waypoints give less than {length} m of path")
    poses = drive.poses[:T]
    if posts:
        w = with_posts(w, posts, make_rng(seed + 104729), poses[:, :2])
    inc, _ = noisy_odometry(poses, alpha, rng, 1.0 / rate)
    lm = w.landmarks
    xyz = np.column_stack([lm.xy, w.landmark_height / 2.0])
    return Flythrough(
        w,
        default_camera() if camera is None else camera,
        SE3(ROBOT_T_OPTICAL, [0.0, 0.0, camera_height]),
        drive.stamp[:T],
        poses,
        inc,
        Landmarks(lm.ids, xyz=xyz, data={"height": np.asarray(w.landmark_height, dtype=float)}),
        seed,
        alpha,
    )
