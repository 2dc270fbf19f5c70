"""``VisualLog``: odometry plus per-frame object sightings in pixels, what visual SLAM consumes.

One row per sighting: the frame (step) it was seen in, the tracker's identity (``-1``: none,
unknown association), the class (detector class or colour bin), the box centre ``uv`` and box
height in pixels. Simulated logs also carry each sighting's true object and the true poses and
landmarks, to score against.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError, ShapeError
from robopercept.geometry import SE3
from robopercept.types import Landmarks

__all__ = ["VisualLog"]


def _col(a: object, name: str, n: int, dtype: type, shape: tuple[int, ...] = ()) -> np.ndarray:
    arr = np.asarray(a, dtype=dtype)
    if arr.shape != (n, *shape):
        raise ShapeError(f"VisualLog.{name}: expected shape {(n, *shape)}, got {arr.shape}")
    return arr


@dataclass(eq=False)
class VisualLog:
    """Camera sightings and odometry over ``T`` frames.

    Attributes
    ----------
    name : str
        Where the log comes from (shown in errors and reports).
    stamp : ndarray (T,)
        Frame times, s, strictly increasing.
    odometry : ndarray (T-1, 3)
        Odometry increments ``(rot1, trans, rot2)`` (rad, m, rad) between frames.
    start : ndarray (3,)
        Planar start pose ``(x, y, theta)`` defining the map frame.
    step, track, cls : ndarray (N,) int
        Frame index (sorted), track id (-1: none) and class of each sighting.
    uv : ndarray (N, 2)
        Box centre, px. ``box_height`` ``(N,)`` px (NaN: unknown).
    camera : PinholeCamera
        The camera's intrinsics (and image size).
    robot_T_camera : SE3
        Camera optical frame -> robot frame (x forward, y left, z up).
    true_id, truth_poses, truth_landmarks
        Simulation only: each sighting's object (-1: false positive), true poses ``(T, 3)`` and
        true 3-D landmark centres.
    """

    name: str
    stamp: np.ndarray
    odometry: np.ndarray
    start: np.ndarray
    step: np.ndarray
    track: np.ndarray
    cls: np.ndarray
    uv: np.ndarray
    camera: PinholeCamera
    robot_T_camera: SE3
    box_height: np.ndarray | None = None
    true_id: np.ndarray | None = None
    truth_poses: np.ndarray | None = None
    truth_landmarks: Landmarks | None = None
    meta: dict[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.stamp = np.asarray(self.stamp, dtype=np.float64).reshape(-1)
        T = len(self.stamp)
        if T < 1:
            raise InvalidInputError(f"{self.name}: no frames")
        if not np.all(np.isfinite(self.stamp)) or np.any(np.diff(self.stamp) <= 0):
            raise InvalidInputError(f"{self.name}: frame stamps must be finite and increasing")
        self.odometry = _col(self.odometry, "odometry", T - 1, np.float64, (3,))
        bad = np.flatnonzero(~np.isfinite(self.odometry).all(axis=1))
        if len(bad):
            raise InvalidInputError(
                f"{self.name}: odometry increment {int(bad[0])} is not finite: "
                f"{self.odometry[bad[0]].tolist()}"
            )
        self.start = _col(self.start, "start", 3, np.float64)
        n = len(np.asarray(self.step).reshape(-1))
        self.step = _col(np.asarray(self.step).reshape(-1), "step", n, np.int64)
        self.track = _col(self.track, "track", n, np.int64)
        self.cls = _col(self.cls, "cls", n, np.int64)
        self.uv = _col(self.uv, "uv", n, np.float64, (2,))
        if n and (self.step.min() < 0 or self.step.max() >= T):
            raise InvalidInputError(
                f"{self.name}: sighting frames must lie in 0..{T - 1}, got {self.step.min()}.."
                f"{self.step.max()}"
            )
        if np.any(np.diff(self.step) < 0):
            raise InvalidInputError(f"{self.name}: sightings must be sorted by frame")
        if self.box_height is None:
            self.box_height = np.full(n, np.nan)
        self.box_height = _col(self.box_height, "box_height", n, np.float64)
        if self.true_id is not None:
            self.true_id = _col(self.true_id, "true_id", n, np.int64)
        if self.truth_poses is not None:
            self.truth_poses = _col(self.truth_poses, "truth_poses", T, np.float64, (3,))

    @property
    def steps(self) -> int:
        """Number of frames ``T``."""
        return len(self.stamp)

    def burst_bounds(self) -> np.ndarray:
        """``(T + 1,)`` offsets: the sightings of frame ``k`` are ``b[k]:b[k + 1]``."""
        return np.searchsorted(self.step, np.arange(self.steps + 1))

    def dead_reckoning(self) -> np.ndarray:
        """Poses ``(T, 3)`` from the start pose and the odometry alone."""
        from robopercept.slam.models import OdometryMotionModel

        m = OdometryMotionModel()
        out = np.empty((self.steps, 3))
        out[0] = self.start
        for k, u in enumerate(self.odometry):
            out[k + 1] = m.predict(out[k], u)[0]
        return out
