"""Position-based visual servoing (PBVS) of an eye-in-hand camera to a pose relative to a target.

The error is ``e = (t, theta u)`` of ``c*_T_c`` (the current camera in the desired camera's
frame); the law (Chaumette & Hutchinson 2006, the ``e = (c*t_c, theta u)`` variant)
``v = -gain R^T t``, ``w = -gain theta u`` (camera frame) drives both to zero exponentially with
the camera centre on a straight line to the goal. Velocities are saturated by one common
factor, so the path keeps its direction. :func:`pre_push_pose` gives the goal of the Jenga arm:
on the target block's axis, ``standoff`` m in front of one of its end faces, looking at it with
the tower's up as the image's up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3, SO3

__all__ = ["ServoCommand", "integrate", "pbvs", "pre_push_pose"]


@dataclass(frozen=True)
class ServoCommand:
    """A camera-frame velocity and the error it comes from.

    ``v (3,)`` m/s and ``w (3,)`` rad/s in the current camera frame; ``error_m`` and
    ``error_rad``: distance and rotation angle to the goal; ``converged`` when both are within
    the tolerances given to :func:`pbvs`; ``saturated`` when the velocity was scaled down.
    """

    v: np.ndarray
    w: np.ndarray
    error_m: float
    error_rad: float
    converged: bool
    saturated: bool

    @property
    def twist(self) -> np.ndarray:
        """``(v, w)`` as one ``(6,)`` vector."""
        return np.r_[self.v, self.w]


def pbvs(
    camera_T_target: SE3,
    desired_camera_T_target: SE3,
    *,
    gain: float = 1.0,
    v_max: float = 0.05,
    w_max: float = 0.5,
    tol_m: float = 0.001,
    tol_rad: float = float(np.deg2rad(0.5)),
) -> ServoCommand:
    """The PBVS velocity that moves the camera from its measured pose to the desired one.

    Parameters
    ----------
    camera_T_target : SE3
        The measured target pose in the camera frame (e.g. a tracker's or the tower fit's).
    desired_camera_T_target : SE3
        The target pose the camera should see at the goal.
    gain : float
        Exponential convergence rate, 1/s.
    v_max, w_max : float
        Saturation of the translational (m/s) and rotational (rad/s) speed.
    tol_m, tol_rad : float
        Convergence tolerances.
    """
    if not (gain > 0 and v_max > 0 and w_max > 0):
        raise InvalidInputError(
            f"pbvs: gain, v_max, w_max must be > 0, got {gain}, {v_max}, {w_max}"
        )
    e = desired_camera_T_target @ camera_T_target.inverse()  # c*_T_c
    R = e.rotation.matrix
    t = e.translation
    tu = e.rotation.log()
    v = -gain * (R.T @ t)
    w = -gain * tu
    s = min(1.0, v_max / max(np.linalg.norm(v), 1e-12), w_max / max(np.linalg.norm(w), 1e-12))
    em, er = float(np.linalg.norm(t)), float(np.linalg.norm(tu))
    return ServoCommand(s * v, s * w, em, er, em <= tol_m and er <= tol_rad, s < 1.0)


def integrate(world_T_camera: SE3, command: ServoCommand, dt: float) -> SE3:
    """The camera pose after applying ``command`` for ``dt`` s (a constant body twist)."""
    return world_T_camera @ SE3.exp(command.twist * float(dt))


def pre_push_pose(
    tower_T_block: SE3,
    *,
    standoff: float = 0.10,
    end: int = 1,
    length: float = 0.075,
) -> SE3:
    """``tower_T_camera`` of the pre-push pose in front of a block's end face.

    On the block's axis, ``standoff`` m from its ``end`` (+1: the +x end face, -1: the -x
    one), the optical axis along the block towards the face, image up = the tower's z.
    """
    if end not in (1, -1):
        raise InvalidInputError(f"end: expected +1 or -1, got {end}")
    if not standoff > 0:
        raise InvalidInputError(f"standoff: expected > 0 m, got {standoff}")
    x = tower_T_block.rotation.matrix[:, 0] * end
    face = tower_T_block.translation + x * length / 2
    eye = face + x * standoff
    z = -x  # looking at the face
    up = np.array([0.0, 0.0, 1.0])
    cx = np.cross(z, up)
    if np.linalg.norm(cx) < 1e-6:
        raise InvalidInputError("pre_push_pose: the block's axis is vertical")
    cx /= np.linalg.norm(cx)
    cy = np.cross(z, cx)
    return SE3(SO3.from_matrix(np.column_stack([cx, cy, z])), eye)
