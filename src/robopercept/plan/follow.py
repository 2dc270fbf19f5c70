"""Path following for a differential-drive robot: pure pursuit with a turn-in-place rule."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.core.validate import as_array, as_points, check_positive
from robopercept.geometry.angles import wrap_angle

__all__ = ["PurePursuit"]


@dataclass
class PurePursuit:
    """Pure pursuit (Coulter 1992) along a dense path ``(K, 2)`` m.

    Each :meth:`command` finds the path point ``lookahead`` m ahead of the robot's progress
    along the path and steers on the arc through it: ``w = 2 v sin(alpha) / L``. Speed
    ``speed`` m/s, slowed near the goal and on tight arcs so that ``|w| <= max_turn_rate``;
    a heading error beyond ``turn_in_place`` rad turns on the spot first.
    """

    path: np.ndarray
    speed: float = 0.5
    lookahead: float = 0.4
    max_turn_rate: float = 1.5
    goal_tolerance: float = 0.05
    turn_in_place: float = 1.0

    def __post_init__(self) -> None:
        self.path = as_points(self.path, "path", 2)
        if len(self.path) < 2:
            raise InvalidInputError(f"path: need at least 2 points, got {len(self.path)}")
        for name in ("speed", "lookahead", "max_turn_rate", "goal_tolerance", "turn_in_place"):
            setattr(self, name, check_positive(getattr(self, name), name))
        seg = np.linalg.norm(np.diff(self.path, axis=0), axis=1)
        self._s = np.concatenate([[0.0], np.cumsum(seg)])
        self._progress = 0  # index of the closest path point so far (never goes back)

    @property
    def length(self) -> float:
        """Path length m."""
        return float(self._s[-1])

    def command(self, pose: object) -> tuple[float, float, bool]:
        """``(v m/s, w rad/s, arrived)`` for the robot at ``pose (3,)``."""
        x, y, th = as_array(pose, "pose", shape=(3,))
        goal = self.path[-1]
        if np.hypot(goal[0] - x, goal[1] - y) <= self.goal_tolerance:
            return 0.0, 0.0, True
        lo = self._progress
        hi = int(np.searchsorted(self._s, self._s[lo] + 2.0 * self.lookahead + 0.5)) + 1
        win = self.path[lo:hi]
        near = lo + int(np.argmin(np.hypot(win[:, 0] - x, win[:, 1] - y)))
        self._progress = near
        k = int(np.searchsorted(self._s, self._s[near] + self.lookahead))
        target = self.path[min(k, len(self.path) - 1)]
        dx, dy = target[0] - x, target[1] - y
        dist = float(np.hypot(dx, dy))
        alpha = float(wrap_angle(np.arctan2(dy, dx) - th))
        if abs(alpha) > self.turn_in_place:
            return 0.0, float(np.clip(2.0 * alpha, -self.max_turn_rate, self.max_turn_rate)), False
        remaining = float(self._s[-1] - self._s[near]) + float(
            np.hypot(*(self.path[near] - (x, y)))
        )
        v = min(self.speed, max(remaining, 0.05) * 1.0)
        curv = 2.0 * np.sin(alpha) / max(dist, 1e-6)
        if abs(curv) * v > self.max_turn_rate:
            v = self.max_turn_rate / abs(curv)
        return v, float(curv * v), False
