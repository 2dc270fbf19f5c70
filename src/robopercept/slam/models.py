"""Motion and measurement models with analytic Jacobians, vectorised over state batches.

States are planar poses ``(x, y, theta)``; landmarks are points ``(x, y)`` (or ``(x, y, z)`` for
the pinhole model). Every method takes batches ``(M, 3)`` (particles, sigma points) and returns
batches; Jacobians are ``(M, dim, 3)`` and ``(M, dim, L)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3
from robopercept.geometry.angles import wrap_angle
from robopercept.geometry.kinematics import odometry_noise_var, unicycle_step

__all__ = [
    "BearingElevationModel",
    "BearingOnlyModel",
    "InverseDepthPixelModel",
    "OdometryMotionModel",
    "PinholePixelModel",
    "RangeBearingModel",
    "VelocityMotionModel",
    "depth_from_height",
    "robot_to_world",
    "triangulate_rays",
]


def _b(states: np.ndarray) -> np.ndarray:
    return np.asarray(states, dtype=np.float64).reshape(-1, 3)


def _one_pose_one_point(states: object, points: object) -> tuple[float, ...] | None:
    """``(x, y, theta, mx, my)`` as Python floats when ``states`` is one pose and ``points`` one
    2-D point (float arrays of 3 and 2 values, any shape), else None (the batch path)."""
    if (
        type(states) is np.ndarray
        and type(points) is np.ndarray
        and states.size == 3
        and points.size == 2
        and states.dtype == np.float64
        and points.dtype == np.float64
    ):
        return (*states.ravel().tolist(), *points.ravel().tolist())
    return None


@dataclass(frozen=True)
class OdometryMotionModel:
    """Odometry ``u = (rot1, trans, rot2)`` with the alpha1..4 noise (Thrun et al., 5.4).

    ``alpha`` are variances per unit² (rad²/rad², rad²/m², m²/m², m²/rad²). ``time_var`` adds
    ``dt * time_var`` to each of ``(rot1, trans, rot2)``'s variances, so that long gaps with no
    commanded motion still grow the uncertainty (unmodelled slip, commands that lag the motion);
    for a zero increment (the robot standing still) it is scaled by ``still_scale``, so that a
    parked robot re-observing the same landmarks does not random-walk (which makes a particle
    filter's map drift along with its particles).
    """

    alpha: tuple[float, float, float, float] = (0.05, 0.01, 0.02, 0.01)
    time_var: tuple[float, float, float] = (0.0, 0.0, 0.0)
    still_scale: float = 0.01
    dim: int = 3

    def __post_init__(self) -> None:
        if len(self.alpha) != 4 or min(self.alpha) < 0:
            raise InvalidInputError(f"alpha: expected 4 non-negative values, got {self.alpha}")

    def predict(self, states: np.ndarray, control: np.ndarray, dt: float = 0.0) -> np.ndarray:
        s = _b(states)
        u = np.asarray(control, dtype=np.float64)
        if s.shape == (1, 3) and u.shape == (3,):  # one filter's step: scalars (as below)
            x, y, th = s[0].tolist()
            r1, t, r2 = u.tolist()
            h = th + r1
            w = h + r2
            return np.array(
                [
                    [
                        x + t * math.cos(h),
                        y + t * math.sin(h),
                        wrap_angle(w),
                    ]
                ]
            )
        r1, t, r2 = (u[..., 0], u[..., 1], u[..., 2])
        h = s[:, 2] + r1
        return np.column_stack(
            [s[:, 0] + t * np.cos(h), s[:, 1] + t * np.sin(h), wrap_angle(h + r2)]
        )

    def noise_var(self, control: np.ndarray, dt: float | np.ndarray = 0.0) -> np.ndarray:
        """Variances of ``(rot1, trans, rot2)`` for controls ``(..., 3)``, shape ``(..., 3)``."""
        u = np.abs(np.asarray(control, dtype=np.float64))
        var = odometry_noise_var(u, self.alpha)
        still = u[..., 0] + u[..., 1] + u[..., 2] < 1e-9  # no commanded motion: standing still
        scale = np.where(still, self.still_scale, 1.0) * np.asarray(dt, dtype=np.float64)
        return var + scale[..., None] * np.asarray(self.time_var)

    def noise_cov(self, control: np.ndarray, dt: float = 0.0) -> np.ndarray:
        """Diagonal control-space covariance ``(3, 3)`` of ``(rot1, trans, rot2)``."""
        u = np.asarray(control, dtype=np.float64).reshape(3)
        if isinstance(dt, (int, float)):  # one step: the same arithmetic on Python floats
            r1, t, r2 = (abs(v) for v in u.tolist())
            a1, a2, a3, a4 = (float(a) for a in self.alpha)
            var = (a1 * r1**2 + a2 * t**2, a3 * t**2 + a4 * (r1**2 + r2**2), a1 * r2**2 + a2 * t**2)
            scale = (self.still_scale if r1 + t + r2 < 1e-9 else 1.0) * float(dt)
            return np.diag(
                [v + scale * float(tv) for v, tv in zip(var, self.time_var, strict=True)]
            )
        return np.diag(self.noise_var(u, dt))

    def sample(
        self, states: np.ndarray, control: np.ndarray, dt: float, rng: np.random.Generator
    ) -> np.ndarray:
        s = _b(states)
        sd = np.sqrt(np.diag(self.noise_cov(control, dt)))
        u = np.asarray(control, dtype=np.float64) + rng.normal(size=(len(s), 3)) * sd
        return self.predict(s, u)

    def jacobians(
        self, state: np.ndarray, control: np.ndarray, dt: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """``G (M, 3, 3)`` w.r.t. the state and ``V (M, 3, 3)`` w.r.t. ``(rot1, trans, rot2)``."""
        s = _b(state)
        r1, t, _ = np.asarray(control, dtype=np.float64).tolist()
        if len(s) == 1:  # one filter's step: two arrays from Python floats
            h = float(s[0, 2]) + r1
            c, sn = math.cos(h), math.sin(h)
            G = np.array([1.0, 0.0, -t * sn, 0.0, 1.0, t * c, 0.0, 0.0, 1.0]).reshape(1, 3, 3)
            V = np.array([-t * sn, c, 0.0, t * c, sn, 0.0, 1.0, 0.0, 1.0]).reshape(1, 3, 3)
            return G, V
        h = s[:, 2] + r1
        c, sn = np.cos(h), np.sin(h)
        m = len(s)
        G = np.broadcast_to(np.eye(3), (m, 3, 3)).copy()
        G[:, 0, 2] = -t * sn
        G[:, 1, 2] = t * c
        V = np.zeros((m, 3, 3))
        V[:, 0, 0], V[:, 0, 1] = -t * sn, c
        V[:, 1, 0], V[:, 1, 1] = t * c, sn
        V[:, 2, 0] = V[:, 2, 2] = 1.0
        return G, V

    def state_cov(self, states: np.ndarray, control: np.ndarray, dt: float = 0.0) -> np.ndarray:
        """Process noise in state space ``V M V^T`` per state ``(M, 3, 3)``."""
        _, V = self.jacobians(states, control, dt)
        return V @ self.noise_cov(control, dt) @ np.swapaxes(V, 1, 2)


@dataclass(frozen=True)
class VelocityMotionModel:
    """Unicycle velocity model ``u = (v, w)`` with the alpha1..6 noise (Thrun et al., 5.3)."""

    alpha: tuple[float, ...] = (0.01, 0.005, 0.005, 0.01, 0.001, 0.001)
    dim: int = 3

    def predict(self, states: np.ndarray, control: np.ndarray, dt: float) -> np.ndarray:
        v, w = (
            np.asarray(control, dtype=np.float64)[..., 0],
            np.asarray(control, dtype=np.float64)[..., 1],
        )
        return unicycle_step(_b(states), v, w, dt)

    def noise_cov(self, control: np.ndarray, dt: float) -> np.ndarray:
        a1, a2, a3, a4, _, _ = self.alpha
        v, w = np.asarray(control, dtype=np.float64)
        return np.diag([a1 * v * v + a2 * w * w, a3 * v * v + a4 * w * w])

    def sample(
        self, states: np.ndarray, control: np.ndarray, dt: float, rng: np.random.Generator
    ) -> np.ndarray:
        s = _b(states)
        a = self.alpha
        v, w = np.asarray(control, dtype=np.float64)
        n = rng.normal(size=(len(s), 3))
        vv = v + n[:, 0] * np.sqrt(a[0] * v * v + a[1] * w * w)
        ww = w + n[:, 1] * np.sqrt(a[2] * v * v + a[3] * w * w)
        g = n[:, 2] * np.sqrt(a[4] * v * v + a[5] * w * w)
        out = unicycle_step(s, vv, ww, dt)
        out[:, 2] = wrap_angle(out[:, 2] + g * dt)
        return out

    def jacobians(
        self, state: np.ndarray, control: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """``G (M, 3, 3)`` and ``V (M, 3, 2)`` (Thrun et al., table 7.2; straight-line limit)."""
        s = _b(state)
        v, w = np.asarray(control, dtype=np.float64)
        th = s[:, 2]
        m = len(s)
        G = np.broadcast_to(np.eye(3), (m, 3, 3)).copy()
        V = np.zeros((m, 3, 2))
        if abs(w * dt) < 1e-9:
            c, sn = np.cos(th), np.sin(th)
            G[:, 0, 2], G[:, 1, 2] = -v * dt * sn, v * dt * c
            V[:, 0, 0], V[:, 1, 0] = dt * c, dt * sn
            V[:, 0, 1], V[:, 1, 1] = -0.5 * v * dt * dt * sn, 0.5 * v * dt * dt * c
            V[:, 2, 1] = dt
            return G, V
        t1 = th + w * dt
        s0, c0, s1, c1 = np.sin(th), np.cos(th), np.sin(t1), np.cos(t1)
        G[:, 0, 2] = v / w * (-c0 + c1)
        G[:, 1, 2] = v / w * (-s0 + s1)
        V[:, 0, 0] = (-s0 + s1) / w
        V[:, 1, 0] = (c0 - c1) / w
        V[:, 0, 1] = v * (s0 - s1) / w**2 + v * c1 * dt / w
        V[:, 1, 1] = -v * (c0 - c1) / w**2 + v * s1 * dt / w
        V[:, 2, 1] = dt
        return G, V


@dataclass(frozen=True)
class RangeBearingModel:
    """``z = (range, bearing)`` of a point landmark from a planar pose; noise ``diag(sr², sb²)``."""

    sigma_range: float = 0.1
    sigma_bearing: float = 0.05
    dim: int = 2

    @property
    def R(self) -> np.ndarray:
        """``diag(sr², sb²)``, built once per model (read-only: a filter reads it per update)."""
        R = self.__dict__.get("_R")
        if R is None:
            R = np.diag([self.sigma_range**2, self.sigma_bearing**2])
            R.flags.writeable = False
            self.__dict__["_R"] = R
        return R

    def predict(self, states: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
        one = _one_pose_one_point(states, landmarks)
        if one is not None:  # one filter's step: scalars beat 8 array calls (5x)
            sx, sy, st, mx, my = one
            dx, dy = mx - sx, my - sy
            a = math.atan2(dy, dx) - st
            return np.array([[math.hypot(dx, dy), wrap_angle(a)]])
        s = _b(states)
        m = np.asarray(landmarks, dtype=np.float64).reshape(-1, 2)
        d = m - s[:, :2]
        return np.column_stack(
            [np.hypot(d[:, 0], d[:, 1]), wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - s[:, 2])]
        )

    def jacobians(self, state: np.ndarray, landmark: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``H_x (M, 2, 3)`` and ``H_m (M, 2, 2)``."""
        one = _one_pose_one_point(state, landmark)
        if one is not None:
            sx, sy, _, mx, my = one
            dx, dy = mx - sx, my - sy
            q = max(dx * dx + dy * dy, 1e-18)
            r = math.sqrt(q)
            a, b, e, f = dx / r, dy / r, -dy / q, dx / q
            return (
                np.array([-a, -b, 0.0, -e, -f, -1.0]).reshape(1, 2, 3),
                np.array([a, b, e, f]).reshape(1, 2, 2),
            )
        s = _b(state)
        m = np.asarray(landmark, dtype=np.float64).reshape(-1, 2)
        d = m - s[:, :2]
        q = np.maximum(d[:, 0] ** 2 + d[:, 1] ** 2, 1e-18)
        r = np.sqrt(q)
        Hm = np.empty((len(s), 2, 2))
        Hm[:, 0, 0], Hm[:, 0, 1] = d[:, 0] / r, d[:, 1] / r
        Hm[:, 1, 0], Hm[:, 1, 1] = -d[:, 1] / q, d[:, 0] / q
        Hx = np.empty((len(s), 2, 3))
        Hx[:, :, :2] = -Hm
        Hx[:, 0, 2], Hx[:, 1, 2] = 0.0, -1.0
        return Hx, Hm

    def residual(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        d = np.asarray(z, dtype=np.float64) - z_hat
        d[..., 1] = wrap_angle(d[..., 1])
        return d

    def inverse(self, states: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Landmark positions ``(M, 2)`` from measurements and ``d m / d z (M, 2, 2)``."""
        s = _b(states)
        z = np.asarray(z, dtype=np.float64).reshape(-1, 2)
        a = s[:, 2] + z[:, 1]
        c, sn = np.cos(a), np.sin(a)
        m = np.column_stack([s[:, 0] + z[:, 0] * c, s[:, 1] + z[:, 0] * sn])
        J = np.empty((len(s), 2, 2))
        J[:, 0, 0], J[:, 0, 1] = c, -z[:, 0] * sn
        J[:, 1, 0], J[:, 1, 1] = sn, z[:, 0] * c
        return m, J


@dataclass(frozen=True)
class BearingOnlyModel:
    """``z = bearing`` of a point landmark (rad); noise ``sb²``."""

    sigma_bearing: float = 0.05
    dim: int = 1

    @property
    def R(self) -> np.ndarray:
        return np.array([[self.sigma_bearing**2]])

    def predict(self, states: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
        return RangeBearingModel().predict(states, landmarks)[:, 1:]

    def jacobians(self, state: np.ndarray, landmark: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Hx, Hm = RangeBearingModel().jacobians(state, landmark)
        return Hx[:, 1:], Hm[:, 1:]

    def residual(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        return wrap_angle(np.asarray(z, dtype=np.float64) - z_hat)

    def triangulate(self, poses: np.ndarray, bearings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Landmark ``(2,)`` from bearings ``(K,)`` seen at poses ``(K, 3)`` (delayed
        initialisation) and its covariance ``(2, 2)`` from the bearing noise.

        Weighted least squares over the lines of sight (weights ``1 / range²``, re-estimated
        twice), so the covariance reflects the real depth uncertainty of a short baseline.
        The point is NaN when it lies behind any of the poses.
        """
        p = _b(poses)
        a = p[:, 2] + np.asarray(bearings, dtype=np.float64).reshape(-1)
        n = np.column_stack([-np.sin(a), np.cos(a)])  # ray normals
        c = np.sum(n * p[:, :2], axis=1)
        w = np.ones(len(p))
        x = np.zeros(2)
        for _ in range(3):
            A = (n * w[:, None]).T @ n
            if np.linalg.cond(A) > 1e12:
                return np.full(2, np.nan), np.full((2, 2), np.inf)
            x = np.linalg.solve(A, (n * w[:, None]).T @ c)
            w = 1.0 / np.maximum(np.sum((x - p[:, :2]) ** 2, axis=1), 1e-6)
        ahead = np.sum((x - p[:, :2]) * np.column_stack([np.cos(a), np.sin(a)]), axis=1) > 0
        if not ahead.all():
            return np.full(2, np.nan), np.full((2, 2), np.inf)
        return x, self.sigma_bearing**2 * np.linalg.inv((n * w[:, None]).T @ n)


def _camera_points(
    states: np.ndarray, landmarks: np.ndarray, robot_T_camera: SE3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """3-D landmarks ``(M, 3)`` in the optical frame of a camera mounted at ``robot_T_camera`` on
    planar robots ``(M, 3)``: the points ``pc (M, 3)`` and their Jacobians ``d pc / d state
    (M, 3, 3)`` and ``d pc / d landmark (M, 3, 3)``."""
    s = _b(states)
    m = np.asarray(landmarks, dtype=np.float64).reshape(-1, 3)
    c, sn = np.cos(s[:, 2]), np.sin(s[:, 2])
    d = m - np.column_stack([s[:, 0], s[:, 1], np.zeros(len(s))])
    pr = np.column_stack([c * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + c * d[:, 1], d[:, 2]])
    Ci = robot_T_camera.inverse()
    Rc = Ci.rotation.matrix
    pc = pr @ Rc.T + Ci.translation
    n = len(pc)
    Rw = np.zeros((n, 3, 3))  # d pr / d m = R(theta)^T
    Rw[:, 0, 0], Rw[:, 0, 1], Rw[:, 1, 0], Rw[:, 1, 1], Rw[:, 2, 2] = c, sn, -sn, c, 1.0
    dpr_dx = np.zeros((n, 3, 3))
    dpr_dx[:, :, :2] = -Rw[:, :, :2]
    dpr_dx[:, 0, 2] = -sn * d[:, 0] + c * d[:, 1]
    dpr_dx[:, 1, 2] = -c * d[:, 0] - sn * d[:, 1]
    return pc, Rc @ dpr_dx, Rc @ Rw


def robot_to_world(states: np.ndarray, rel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame points ``rel (M, 3)`` at planar poses ``(M, 3)`` -> world points ``(M, 3)``
    and the rotations ``(M, 3, 3)`` that carry robot-frame covariances to the world."""
    s = _b(states)
    r = np.asarray(rel, dtype=np.float64).reshape(-1, 3)
    c, sn = np.cos(s[:, 2]), np.sin(s[:, 2])
    out = np.column_stack(
        [s[:, 0] + c * r[:, 0] - sn * r[:, 1], s[:, 1] + sn * r[:, 0] + c * r[:, 1], r[:, 2]]
    )
    Rz = np.zeros((len(s), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -sn, sn, c, 1.0
    return out, Rz


def triangulate_rays(
    origins: np.ndarray, directions: np.ndarray, sigma_angle: float
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares intersection ``(3,)`` of rays and its covariance ``(3, 3)``.

    ``origins (K, 3)`` are the camera centres and ``directions (K, 3)`` the rays (any length)
    in one frame; ``sigma_angle`` (rad) is each ray's angular noise, so the point's distance to
    ray ``k`` has the standard deviation ``range_k * sigma_angle``. The weights ``1 / range²``
    are re-estimated twice; the covariance is the inverse of the weighted normal matrix.
    Returns NaN and an infinite covariance when the rays are (nearly) parallel or the point
    lies behind any camera.
    """
    c = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    proj = np.eye(3) - d[:, :, None] * d[:, None, :]  # (K, 3, 3) projectors off each ray
    w = np.ones(len(c))
    x = np.zeros(3)
    A = np.eye(3)
    for _ in range(3):
        A = np.einsum("k,kij->ij", w, proj) / sigma_angle**2
        if len(c) < 2 or np.linalg.cond(A) > 1e12:
            return np.full(3, np.nan), np.full((3, 3), np.inf)
        x = np.linalg.solve(A, np.einsum("k,kij,kj->i", w, proj, c) / sigma_angle**2)
        w = 1.0 / np.maximum(np.sum((x - c) ** 2, axis=1), 1e-6)
    if not np.all(np.sum((x - c) * d, axis=1) > 0):
        return np.full(3, np.nan), np.full((3, 3), np.inf)
    return x, np.linalg.inv(A)


def depth_from_height(
    height_px: np.ndarray, height_m: float, fy: float, sigma_px: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Depth along the optical axis (m) of an upright object of known ``height_m`` whose image
    is ``height_px`` tall (pinhole, object facing the camera), and its variance (m²) from a
    box-height error of ``sigma_px`` (the two box edges, each ``sigma_px``)."""
    h = np.asarray(height_px, dtype=np.float64)
    if np.any(h <= 0):
        raise InvalidInputError(f"height_px: expected > 0 px, got {h[h <= 0][:3]}")
    z = fy * height_m / h
    return z, (z * np.sqrt(2.0) * sigma_px / h) ** 2


@dataclass(frozen=True)
class PinholePixelModel:
    """Pixel ``uv`` of a 3-D landmark seen by a camera on a planar robot.

    ``robot_T_camera`` maps camera-optical-frame points to the robot frame (z up);
    noise ``sigma_px²`` per axis.
    """

    camera: PinholeCamera
    robot_T_camera: SE3 = field(default_factory=lambda: SE3.identity())
    sigma_px: float = 1.0
    dim: int = 2

    @property
    def R(self) -> np.ndarray:
        return np.eye(2) * self.sigma_px**2

    landmark_dim = 3

    def predict(self, states: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
        pc = _camera_points(states, landmarks, self.robot_T_camera)[0]
        uv, _ = self.camera.project(pc)
        return uv

    def jacobians(self, state: np.ndarray, landmark: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``H_x (M, 2, 3)`` and ``H_m (M, 2, 3)``."""
        pc, dx, dm = _camera_points(state, landmark, self.robot_T_camera)
        _, _, J = self.camera.project_jacobian(pc)
        return J @ dx, J @ dm

    def depth(self, states: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
        """Depth ``(M,)`` m of the landmarks along the optical axis (<= 0: behind the camera)."""
        return _camera_points(states, landmarks, self.robot_T_camera)[0][:, 2]

    def rays(self, states: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera centres ``(M, 3)`` and unit viewing rays ``(M, 3)`` in the world of pixels
        ``uv (M, 2)`` seen from planar poses ``(M, 3)``."""
        s = _b(states)
        T = self.robot_T_camera
        ray_cam = self.camera.bearing(np.asarray(uv, dtype=np.float64).reshape(-1, 2))
        ray_robot = ray_cam @ T.rotation.matrix.T
        centres, Rz = robot_to_world(s, np.broadcast_to(T.translation, (len(s), 3)))
        return centres, np.einsum("mij,mj->mi", Rz, ray_robot)

    def residual(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        return np.asarray(z, dtype=np.float64) - z_hat


@dataclass(frozen=True)
class BearingElevationModel:
    """``z = (bearing, elevation)`` (rad) of a 3-D landmark in the optical frame of a camera
    mounted at ``robot_T_camera`` on a planar robot: bearing positive to the left, elevation
    positive up (the landmark table's convention); noise ``diag(sb², se²)``."""

    robot_T_camera: SE3 = field(default_factory=lambda: SE3.identity())
    sigma_bearing: float = 0.005
    sigma_elevation: float = 0.005
    dim: int = 2
    landmark_dim = 3

    @property
    def R(self) -> np.ndarray:
        return np.diag([self.sigma_bearing**2, self.sigma_elevation**2])

    def predict(self, states: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
        pc = _camera_points(states, landmarks, self.robot_T_camera)[0]
        rho = np.hypot(pc[:, 0], pc[:, 2])
        return np.column_stack([np.arctan2(-pc[:, 0], pc[:, 2]), np.arctan2(-pc[:, 1], rho)])

    def jacobians(self, state: np.ndarray, landmark: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``H_x (M, 2, 3)`` and ``H_m (M, 2, 3)``."""
        pc, dx, dm = _camera_points(state, landmark, self.robot_T_camera)
        x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
        rho2 = np.maximum(x * x + z * z, 1e-18)
        rho = np.sqrt(rho2)
        r2 = rho2 + y * y
        J = np.zeros((len(pc), 2, 3))
        J[:, 0, 0], J[:, 0, 2] = -z / rho2, x / rho2
        J[:, 1, 0], J[:, 1, 1], J[:, 1, 2] = y * x / (rho * r2), -rho / r2, y * z / (rho * r2)
        return J @ dx, J @ dm

    def residual(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        d = np.asarray(z, dtype=np.float64) - z_hat
        d[..., 0] = wrap_angle(d[..., 0])
        return d


def _rot_z(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``R_z(theta) (M, 3, 3)`` and its derivative."""
    c, sn = np.cos(theta), np.sin(theta)
    R = np.zeros((len(c), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -sn, sn, c, 1.0
    D = np.zeros((len(c), 3, 3))
    D[:, 0, 0], D[:, 0, 1], D[:, 1, 0], D[:, 1, 1] = -sn, -c, c, -sn
    return R, D


@dataclass(frozen=True)
class InverseDepthPixelModel:
    """Pixel ``uv`` of a landmark in inverse-depth form (Civera et al. 2008) seen by a camera
    mounted at ``robot_T_camera`` on a planar robot.

    A landmark is ``(cx, cy, cz, azimuth, elevation, rho)``: the world position of the camera
    that first saw it, the world direction of that ray (azimuth about z from x, elevation up
    from the xy plane, rad) and the inverse of the depth along it (1/m). The point is
    ``c + m(azimuth, elevation) / rho``; the model uses ``R_cw (rho (c - c_cam) + m)``, which
    projects to the same pixel and stays finite for points at infinity (``rho = 0``), so a
    single sighting initialises a landmark with an honest, nearly Gaussian depth uncertainty.
    """

    camera: PinholeCamera
    robot_T_camera: SE3 = field(default_factory=lambda: SE3.identity())
    sigma_px: float = 1.0
    dim: int = 2
    landmark_dim = 6

    @property
    def R(self) -> np.ndarray:
        return np.eye(2) * self.sigma_px**2

    def _parts(self, states: np.ndarray, landmarks: np.ndarray) -> tuple[np.ndarray, ...]:
        s = _b(states)
        y = np.asarray(landmarks, dtype=np.float64).reshape(-1, 6)
        Rz, dRz = _rot_z(s[:, 2])
        Rrc = self.robot_T_camera.rotation.matrix
        t = self.robot_T_camera.translation
        ccam = np.column_stack([s[:, 0], s[:, 1], np.zeros(len(s))]) + Rz @ t
        az, el, rho = y[:, 3], y[:, 4], y[:, 5]
        ce, se, ca, sa = np.cos(el), np.sin(el), np.cos(az), np.sin(az)
        m = np.column_stack([ce * ca, ce * sa, se])
        q = rho[:, None] * (y[:, :3] - ccam) + m  # world, scaled by rho
        Rcw = Rrc.T @ np.swapaxes(Rz, 1, 2)  # (M, 3, 3) world -> optical
        pc = np.einsum("mij,mj->mi", Rcw, q)
        return s, y, Rz, dRz, Rrc, t, ccam, m, q, Rcw, pc, (ce, se, ca, sa)

    def predict(self, states: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
        pc = self._parts(states, landmarks)[10]
        return self.camera.project(pc)[0]

    def in_front(self, states: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
        """Whether each landmark lies in front of the camera ``(M,)`` (points at infinity and
        beyond count by their direction)."""
        return self._parts(states, landmarks)[10][:, 2] > 0

    def depth(self, states: np.ndarray, landmarks: np.ndarray) -> np.ndarray:
        """Depth ``(M,)`` m along the optical axis (inf for ``rho <= 0`` in front)."""
        pc = self._parts(states, landmarks)[10]
        rho = np.asarray(landmarks, dtype=np.float64).reshape(-1, 6)[:, 5]
        with np.errstate(divide="ignore"):
            return np.where(
                rho > 0, pc[:, 2] / np.maximum(rho, 1e-300), np.where(pc[:, 2] > 0, np.inf, -np.inf)
            )

    def landmark_noise(
        self, states: np.ndarray, landmarks: np.ndarray, Sg: np.ndarray, Hm: np.ndarray
    ) -> np.ndarray:
        """The pixel noise ``(M, 2, 2)`` px^2 of sightings of landmarks with covariances
        ``Sg (M, 6, 6)``: :attr:`R` plus :meth:`rho_curvature_cov` (the estimators'
        measurement noise for inverse-depth landmarks)."""
        Sg = np.asarray(Sg, dtype=np.float64).reshape(-1, 6, 6)
        return self.R + self.rho_curvature_cov(states, landmarks, Sg[:, 5, 5], Hm)

    def rho_curvature_cov(
        self,
        states: np.ndarray,
        landmarks: np.ndarray,
        var_rho: np.ndarray,
        Hm: np.ndarray | None = None,
    ) -> np.ndarray:
        """Second-order EKF term of the pixel in ``rho``: ``(M, 2, 2)`` px^2.

        The camera-frame vector ``h = rho (c - c_cam) + m`` is affine in ``rho``, so the pixel
        is a ratio of affine functions with ``d2uv/drho2 = -2 (b1 / b0) duv/drho`` (``b0``,
        ``b1`` the optical-axis components of ``h`` and of ``c - c_cam``). The innovation
        covariance gains the variance of the neglected term ``uv'' drho^2 / 2``:
        ``uv'' uv''^T var_rho^2 / 2``, along the epipolar line. It is small while the camera is
        near the anchor and grows when the camera moves along a ray whose depth is unknown
        (Civera et al.'s linearity index ``4 sd |b1 / b0|``), where a first-order update
        claims depth information the pixel does not hold. ``Hm`` ``(M, 2, 6)``: the landmark
        Jacobians when the caller has them.
        """
        parts = self._parts(states, landmarks)
        y, ccam, Rcw, pc = parts[1], parts[6], parts[9], parts[10]
        b1 = np.einsum("mj,mj->m", Rcw[:, 2, :], y[:, :3] - ccam)
        b0 = pc[:, 2]
        if Hm is None:
            _, Hm = self.jacobians(states, landmarks)
        with np.errstate(divide="ignore", invalid="ignore"):
            u2 = -2.0 * (b1 / b0)[:, None] * Hm[:, :, 5]
        v = np.asarray(var_rho, dtype=np.float64).reshape(-1)
        return 0.5 * np.einsum("mi,mj->mij", u2, u2) * (v**2)[:, None, None]

    def jacobians(self, state: np.ndarray, landmark: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``H_x (M, 2, 3)`` and ``H_m (M, 2, 6)``."""
        s, y, _Rz, dRz, Rrc, t, ccam, _m, q, Rcw, pc, (ce, se, ca, sa) = self._parts(
            state, landmark
        )
        _, _, Jp = self.camera.project_jacobian(pc)
        rho = y[:, 5]
        n = len(s)
        dq = np.zeros((n, 3, 6))
        dq[:, 0, 0] = dq[:, 1, 1] = dq[:, 2, 2] = rho
        dq[:, :, 3] = np.column_stack([-ce * sa, ce * ca, np.zeros(n)])
        dq[:, :, 4] = np.column_stack([-se * ca, -se * sa, ce])
        dq[:, :, 5] = y[:, :3] - ccam
        Hm = Jp @ Rcw @ dq
        dccam = np.zeros((n, 3, 3))
        dccam[:, 0, 0] = dccam[:, 1, 1] = 1.0
        dccam[:, :, 2] = dRz @ t
        dq_dx = -rho[:, None, None] * dccam
        dpc = Rcw @ dq_dx
        dpc[:, :, 2] += np.einsum("ij,mkj,mk->mi", Rrc.T, dRz, q)  # d R_z^T / d theta q
        return Jp @ dpc, Hm

    def residual(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        return np.asarray(z, dtype=np.float64) - z_hat

    def initial(
        self, states: np.ndarray, uv: np.ndarray, rho: float | np.ndarray, eps: float = 1e-6
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A landmark ``(M, 6)`` from pixels ``uv (M, 2)`` seen from poses ``(M, 3)`` at inverse
        depth ``rho``, with its Jacobians w.r.t. the pose ``(M, 6, 3)`` and the pixel
        ``(M, 6, 2)`` (central differences; the ``rho`` row is zero in both)."""
        s = _b(states)
        u = np.broadcast_to(np.asarray(uv, dtype=np.float64).reshape(-1, 2), (len(s), 2))
        r = np.broadcast_to(np.asarray(rho, dtype=np.float64), (len(s),))

        def f(x: np.ndarray, z: np.ndarray) -> np.ndarray:
            c, d = PinholePixelModel(self.camera, self.robot_T_camera).rays(x, z)
            az = np.arctan2(d[:, 1], d[:, 0])
            el = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
            return np.column_stack([c, az, el, r])

        y = f(s, u)
        Jx, Ju = np.zeros((len(s), 6, 3)), np.zeros((len(s), 6, 2))
        for i in range(3):
            d = np.zeros(3)
            d[i] = eps
            dy = f(s + d, u) - f(s - d, u)
            dy[:, 3] = wrap_angle(dy[:, 3])
            Jx[:, :, i] = dy / (2 * eps)
        for i in range(2):
            d = np.zeros(2)
            d[i] = 1e-3
            dy = f(s, u + d) - f(s, u - d)
            dy[:, 3] = wrap_angle(dy[:, 3])
            Ju[:, :, i] = dy / 2e-3
        return y, Jx, Ju

    @staticmethod
    def to_xyz(landmarks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points ``(M, 3)`` (NaN for ``rho <= 0``) and ``d point / d landmark (M, 3, 6)``."""
        y = np.asarray(landmarks, dtype=np.float64).reshape(-1, 6)
        az, el, rho = y[:, 3], y[:, 4], y[:, 5]
        ce, se, ca, sa = np.cos(el), np.sin(el), np.cos(az), np.sin(az)
        m = np.column_stack([ce * ca, ce * sa, se])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(rho > 0, 1.0 / rho, np.nan)
        p = y[:, :3] + inv[:, None] * m
        J = np.zeros((len(y), 3, 6))
        J[:, 0, 0] = J[:, 1, 1] = J[:, 2, 2] = 1.0
        J[:, :, 3] = inv[:, None] * np.column_stack([-ce * sa, ce * ca, np.zeros(len(y))])
        J[:, :, 4] = inv[:, None] * np.column_stack([-se * ca, -se * sa, ce])
        J[:, :, 5] = -(inv**2)[:, None] * m
        return p, J
