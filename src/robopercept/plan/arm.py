"""Serial arms with revolute joints.

Forward kinematics, the geometric Jacobian, inverse kinematics by damped least squares (joint
limits, null-space secondary task), analytic IK for a planar 3-link arm, resolved-rate Cartesian
control and reachability maps.

An arm is a chain ``base @ origin_1 @ Rot(axis_1, q_1) @ origin_2 @ ... @ Rot(axis_n, q_n) @
tool`` of fixed transforms and joint rotations, built from standard or modified (Craig) DH
parameters or from a URDF subset. Everything is batched over configurations ``q (B, n)`` rad;
poses are ``(B, 4, 4)`` homogeneous transforms in the base's frame (m).
"""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError, ShapeError
from robopercept.core.rng import make_rng
from robopercept.core.status import Status
from robopercept.core.validate import as_array, check_positive

__all__ = [
    "IKResult",
    "SerialArm",
    "panda_arm",
    "planar_arm",
    "planar_ik",
    "reachability_map",
    "resolved_rate_step",
]


def _rot_axis(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotations ``(B, 3, 3)`` by angles ``q (B,)`` about the unit ``axis (3,)`` (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _tf(rot: np.ndarray | None = None, trans: np.ndarray | None = None) -> np.ndarray:
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    if trans is not None:
        t[:3, 3] = trans
    return t


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _rot_log(r: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(B, 3)`` of rotations ``(B, 3, 3)`` (stable near 0 and pi)."""
    cos = np.clip((np.trace(r, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    ang = np.arccos(cos)
    w = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], 1)
    s = np.sin(ang)
    small = s < 1e-6
    scale = np.where(small, 0.5 + ang**2 / 12, ang / (2 * np.where(small, 1.0, s)))
    out = w * scale[:, None]
    near_pi = small & (ang > 3.0)
    if near_pi.any():  # axis from the diagonal of (R + I) / 2
        m = (r[near_pi] + np.eye(3)) / 2
        axis = np.sqrt(np.clip(np.diagonal(m, axis1=1, axis2=2), 0, None))
        sign = np.where(m[:, 0, 1] < 0, -1.0, 1.0), np.where(m[:, 0, 2] < 0, -1.0, 1.0)
        axis[:, 1] *= sign[0]
        axis[:, 2] *= sign[1]
        out[near_pi] = axis / np.linalg.norm(axis, axis=1, keepdims=True) * ang[near_pi, None]
    return out


@dataclass
class IKResult:
    """Per target (batch ``B``).

    Joint angles ``q (B, n)``, ``status (B,)`` (``ok`` or ``unreachable``), position error m and
    orientation error rad at the returned ``q``, iterations used; ``seconds`` for the whole
    batch.
    """

    q: np.ndarray
    status: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    seconds: float

    @property
    def ok(self) -> np.ndarray:
        """True when the status is ``ok``."""
        return self.status == Status.OK


@dataclass
class SerialArm:
    """A chain of ``n`` revolute joints.

    ``origins (n, 4, 4)`` fixed transforms before each joint, unit ``axes (n, 3)`` in the joint
    frame, ``limits (n, 2)`` rad, ``base`` and ``tool`` ``(4, 4)``.

    Joint ``i``'s zero angle is ``offsets[i]`` rad.
    """

    origins: np.ndarray
    axes: np.ndarray
    limits: np.ndarray
    base: np.ndarray = field(default_factory=lambda: np.eye(4))
    tool: np.ndarray = field(default_factory=lambda: np.eye(4))
    offsets: np.ndarray | None = None
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.origins = as_array(self.origins, "origins", shape=(None, 4, 4))
        n = len(self.origins)
        if n == 0:
            raise InvalidInputError("SerialArm: needs at least one joint")
        ax = as_array(self.axes, "axes", shape=(n, 3))
        norm = np.linalg.norm(ax, axis=1)
        if np.any(norm < 1e-9):
            raise InvalidInputError(f"axes: joint {int(np.argmin(norm))} has a zero axis")
        self.axes = ax / norm[:, None]
        self.limits = as_array(self.limits, "limits", shape=(n, 2), finite=False)
        if np.any(np.isnan(self.limits)) or np.any(self.limits[:, 1] <= self.limits[:, 0]):
            raise InvalidInputError(
                f"limits: each row must be (low, high) with low < high, got {self.limits}"
            )
        self.base = as_array(self.base, "base", shape=(4, 4))
        self.tool = as_array(self.tool, "tool", shape=(4, 4))
        self.offsets = (
            np.zeros(n) if self.offsets is None else as_array(self.offsets, "offsets", shape=(n,))
        )
        if not self.names:
            self.names = tuple(f"joint{i + 1}" for i in range(n))

    # construction ---------------------------------------------------------------------------
    @classmethod
    def from_dh(
        cls,
        dh: np.ndarray,
        limits: np.ndarray,
        *,
        modified: bool = False,
        base: np.ndarray | None = None,
        tool: np.ndarray | None = None,
    ) -> SerialArm:
        """From DH rows ``(n, 4)`` = ``a, alpha, d, theta_offset`` (m, rad).

        Standard DH: ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` per link; ``modified=True``
        (Craig): ``Rx(alpha) Tx(a) Rz(theta) Tz(d)``.
        """
        dh = as_array(dh, "dh", shape=(None, 4))
        n = len(dh)

        def rx(al: float) -> np.ndarray:
            c, s = np.cos(al), np.sin(al)
            return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

        origins = np.zeros((n, 4, 4))
        tool_m = np.eye(4) if tool is None else as_array(tool, "tool", shape=(4, 4))
        if modified:
            for i, (a, al, d, _) in enumerate(dh):
                origins[i] = _tf(rx(al), [a, 0, 0]) @ _tf(trans=[0, 0, d])
            tip = tool_m
        else:
            post = [_tf(trans=[0, 0, d]) @ _tf(trans=[a, 0, 0]) @ _tf(rx(al)) for a, al, d, _ in dh]
            origins[0] = np.eye(4)
            for i in range(1, n):
                origins[i] = post[i - 1]
            tip = post[-1] @ tool_m
        return cls(
            origins,
            np.tile([0.0, 0.0, 1.0], (n, 1)),
            limits,
            base=np.eye(4) if base is None else base,
            tool=tip,
            offsets=dh[:, 3],
        )

    @classmethod
    def from_urdf(cls, path: str | Path, *, tip: str | None = None) -> SerialArm:
        """The revolute chain of a URDF file from its root link to ``tip`` (default: the last link).

        ``fixed`` joints fold into the transforms, other joint types are rejected.
        """
        path = Path(path)
        try:
            root = ET.parse(path).getroot()
        except (ET.ParseError, OSError) as exc:
            raise DatasetFormatError(f"cannot read URDF ({exc})", path) from None
        joints = {}
        for j in root.iter("joint"):
            parent, child = j.find("parent"), j.find("child")
            if parent is None or child is None:
                raise DatasetFormatError(f"joint {j.get('name')!r} lacks parent or child", path)
            joints[child.get("link")] = j
        children = {j.find("parent").get("link") for j in joints.values()}  # type: ignore[union-attr]
        leaves = [c for c in joints if c not in children]
        if tip is None:
            if len(leaves) != 1:
                raise DatasetFormatError(
                    f"the URDF has {len(leaves)} leaf links {leaves}: pass tip=", path
                )
            tip = leaves[0]
        chain = []
        link = tip
        while link in joints:
            chain.append(joints[link])
            link = joints[link].find("parent").get("link")  # type: ignore[union-attr]
        if not chain:
            raise DatasetFormatError(f"link {tip!r} has no joints above it", path)
        chain.reverse()
        origins, axes, limits, names = [], [], [], []
        pending = np.eye(4)
        for j in chain:
            o = j.find("origin")
            xyz = np.fromstring(o.get("xyz", "0 0 0"), sep=" ") if o is not None else np.zeros(3)
            rpy = np.fromstring(o.get("rpy", "0 0 0"), sep=" ") if o is not None else np.zeros(3)
            if xyz.shape != (3,) or rpy.shape != (3,):
                raise DatasetFormatError(
                    f"joint {j.get('name')!r}: origin needs 3 xyz and 3 rpy numbers", path
                )
            t = pending @ _tf(_rpy(*rpy), xyz)
            kind = j.get("type")
            if kind == "fixed":
                pending = t
                continue
            if kind not in ("revolute", "continuous"):
                raise DatasetFormatError(
                    f"joint {j.get('name')!r}: type {kind!r} is not supported (revolute, continuous, fixed)",
                    path,
                )
            a = j.find("axis")
            axes.append(
                np.fromstring(a.get("xyz", "1 0 0"), sep=" ")
                if a is not None
                else np.array([1.0, 0, 0])
            )
            lim = j.find("limit")
            if kind == "continuous" or lim is None:
                limits.append([-np.pi, np.pi])
            else:
                limits.append([float(lim.get("lower", -np.pi)), float(lim.get("upper", np.pi))])
            origins.append(t)
            names.append(j.get("name", f"joint{len(names) + 1}"))
            pending = np.eye(4)
        return cls(
            np.array(origins), np.array(axes), np.array(limits), tool=pending, names=tuple(names)
        )

    @property
    def n_joints(self) -> int:
        """Number of joints ``n``."""
        return len(self.origins)

    def _q(self, q: object) -> tuple[np.ndarray, bool]:
        a = as_array(q, "q")
        single = a.ndim == 1
        a = np.atleast_2d(a)
        if a.ndim != 2 or a.shape[1] != self.n_joints:
            raise ShapeError(
                f"q: expected ({self.n_joints},) or (B, {self.n_joints}), got {np.shape(q)}"
            )
        return a, single

    # kinematics -----------------------------------------------------------------------------
    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint frames after each rotation ``(B, n, 4, 4)`` and the tool pose ``(B, 4, 4)``."""
        b = len(q)
        t = np.broadcast_to(self.base, (b, 4, 4)).copy()
        frames = np.empty((b, self.n_joints, 4, 4))
        for i in range(self.n_joints):
            t = t @ self.origins[i]
            rot = np.zeros((b, 4, 4))
            rot[:, :3, :3] = _rot_axis(self.axes[i], q[:, i] + self.offsets[i])
            rot[:, 3, 3] = 1.0
            t = t @ rot
            frames[:, i] = t
        return frames, t @ self.tool

    def fk(self, q: object) -> np.ndarray:
        """Tool poses ``(B, 4, 4)`` (or ``(4, 4)`` for one ``q (n,)``)."""
        qa, single = self._q(q)
        pose = self._frames(qa)[1]
        return pose[0] if single else pose

    def link_points(self, q: object, per_link: int = 5) -> np.ndarray:
        """Skeleton points ``(B, K, 3)`` m for collision checks.

        ``per_link`` points along each straight segment between consecutive joint origins and
        the tool, base included.
        """
        qa, _ = self._q(q)
        frames, tip = self._frames(qa)
        joints = np.concatenate(
            [
                np.broadcast_to(self.base[:3, 3], (len(qa), 1, 3)),
                frames[:, :, :3, 3],
                tip[:, None, :3, 3],
            ],
            axis=1,
        )
        t = np.linspace(0.0, 1.0, int(per_link), endpoint=False)
        seg = (
            joints[:, :-1, None, :]
            + t[None, None, :, None] * np.diff(joints, axis=1)[:, :, None, :]
        )
        return np.concatenate([seg.reshape(len(qa), -1, 3), tip[:, None, :3, 3]], axis=1)

    def jacobian(self, q: object) -> np.ndarray:
        """Geometric Jacobian ``(B, 6, n)``.

        Rows ``v (3)`` m/rad then ``omega (3)``, in the base frame, for the tool origin.
        """
        qa, single = self._q(q)
        jac = self._jacobian(qa)[0]
        return jac[0] if single else jac

    def _jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        frames, tip = self._frames(q)
        z = np.einsum("bnij,nj->bni", frames[:, :, :3, :3], self.axes)
        r = tip[:, None, :3, 3] - frames[:, :, :3, 3]
        jac = np.concatenate([np.cross(z, r), z], axis=2).transpose(0, 2, 1)
        return jac, tip

    def ik(
        self,
        target: object,
        *,
        q0: object | None = None,
        position_only: bool = False,
        tol_position: float = 1e-4,
        tol_orientation: float = 1e-3,
        max_iterations: int = 150,
        damping: float = 0.05,
        restarts: int = 10,
        null_gain: float = 0.0,
        seed: int | np.random.Generator = 0,
    ) -> IKResult:
        """Damped-least-squares IK for target tool poses ``(B, 4, 4)`` (or one ``(4, 4)``), batched.

        ``dq = J^T (J J^T + lambda^2 I)^-1 e`` with the damping raised when a step does not
        reduce the error, steps clipped into the joint limits, and a null-space pull toward
        mid-range of strength ``null_gain`` (off by default: on 1000 random Panda poses 0.1
        lowers the success rate from 99.7 % to 99.0 %), joints at a limit that the step
        pushes outward frozen for that step.

        Targets not within ``tol_position`` m and ``tol_orientation`` rad after
        ``max_iterations`` retry from ``restarts`` random configurations; those still
        failing come back with status ``unreachable`` (their best ``q`` and its errors are
        kept). ``q0 (B, n)`` or ``(n,)`` defaults to mid-range.
        """
        t0 = time.perf_counter()
        tgt = as_array(target, "target")
        single = tgt.ndim == 2
        tgt = np.atleast_3d(tgt) if not single else tgt[None]
        if tgt.ndim != 3 or tgt.shape[1:] != (4, 4):
            raise ShapeError(f"target: expected (4, 4) or (B, 4, 4) poses, got {np.shape(target)}")
        b = len(tgt)
        mid = self.limits.mean(axis=1)
        lim = np.where(np.isfinite(self.limits), self.limits, np.sign(self.limits) * 1e3)
        if q0 is None:
            q = np.broadcast_to(mid, (b, self.n_joints)).copy()
        else:
            q = np.broadcast_to(self._q(q0)[0], (b, self.n_joints)).copy()
        tol_p = check_positive(tol_position, "tol_position")
        tol_o = check_positive(tol_orientation, "tol_orientation")
        rng = make_rng(seed)
        best_q = q.copy()
        best_err = np.full((b, 2), np.inf)
        iters = np.zeros(b, dtype=np.int64)
        todo = np.arange(b)
        for attempt in range(restarts + 1):
            if attempt:
                q = lim[:, 0] + rng.random((len(todo), self.n_joints)) * (lim[:, 1] - lim[:, 0])
            else:
                q = q[todo]
            qe, pe, oe, it = self._dls(
                q,
                tgt[todo],
                lim,
                mid,
                position_only,
                tol_p,
                tol_o,
                max_iterations,
                damping,
                null_gain,
            )
            better = (pe / tol_p + (0 if position_only else oe / tol_o)) < (
                best_err[todo, 0] / tol_p + (0 if position_only else best_err[todo, 1] / tol_o)
            )
            best_q[todo[better]] = qe[better]
            best_err[todo[better]] = np.stack([pe, oe], 1)[better]
            iters[todo] += it
            done = (pe <= tol_p) & (position_only | (oe <= tol_o))
            todo = todo[~done]
            if len(todo) == 0:
                break
        status = np.full(b, Status.OK, dtype=object)
        status[todo] = Status.UNREACHABLE
        res = IKResult(
            best_q, status, best_err[:, 0], best_err[:, 1], iters, time.perf_counter() - t0
        )
        if single:
            res = IKResult(
                res.q[0],
                res.status[:1],
                res.position_error[:1],
                res.orientation_error[:1],
                res.iterations[:1],
                res.seconds,
            )
        return res

    def _dls(self, q, tgt, lim, mid, position_only, tol_p, tol_o, max_it, damping, null_gain):
        b, _n = q.shape
        lam = np.full(b, damping)
        rows = slice(0, 3) if position_only else slice(0, 6)
        iters = np.zeros(b, dtype=np.int64)

        def error(q_, t_):
            jac, tip = self._jacobian(q_)
            e = np.concatenate(
                [
                    t_[:, :3, 3] - tip[:, :3, 3],
                    _rot_log(t_[:, :3, :3] @ tip[:, :3, :3].transpose(0, 2, 1)),
                ],
                1,
            )
            return jac, e

        jac, e = error(q, tgt)
        active = np.ones(b, dtype=bool)
        span = lim[:, 1] - lim[:, 0]
        for _ in range(max_it):
            pe = np.linalg.norm(e[:, :3], axis=1)
            oe = np.linalg.norm(e[:, 3:], axis=1)
            active = ~((pe <= tol_p) & (position_only | (oe <= tol_o)))
            if not active.any():
                break
            idx = np.flatnonzero(active)
            j = jac[idx][:, rows]
            ee = e[idx][:, rows]
            m = j.shape[1]
            qi = q[idx]
            for _clamp in range(2):
                # a joint at a limit that the step pushes further out is frozen for this step
                jjt = j @ j.transpose(0, 2, 1) + (lam[idx] ** 2)[:, None, None] * np.eye(m)
                x = np.linalg.solve(jjt, ee[..., None])[..., 0]
                dq = np.einsum("bmn,bm->bn", j, x)
                # the null-space projector uses a small fixed damping: the adaptive one leaks
                # the secondary task into the primary when it grows
                jj0 = j @ j.transpose(0, 2, 1) + 1e-6 * np.eye(m)
                pinv = np.einsum("bmn,bmk->bnk", j, np.linalg.solve(jj0, j))
                # null-space pull toward mid-range (scaled by joint span)
                pull = null_gain * (mid - qi) / span * span.mean()
                dq += pull - np.einsum("bnk,bk->bn", pinv, pull)
                stuck = ((qi <= lim[:, 0] + 1e-9) & (dq < 0)) | (
                    (qi >= lim[:, 1] - 1e-9) & (dq > 0)
                )
                if not stuck.any():
                    break
                j = j * ~stuck[:, None, :]
            dq[stuck] = 0.0
            step = np.max(np.abs(dq), axis=1, keepdims=True)
            dq *= np.minimum(1.0, 0.5 / np.maximum(step, 1e-12))  # at most 0.5 rad per joint
            qn = np.clip(qi + dq, lim[:, 0], lim[:, 1])
            jn, en = error(qn, tgt[idx])
            old = np.linalg.norm(ee, axis=1)
            new = np.linalg.norm(en[:, rows], axis=1)
            acc = new < old
            sel = idx[acc]
            q[sel], jac[sel], e[sel] = qn[acc], jn[acc], en[acc]
            lam[sel] = np.maximum(lam[sel] * 0.5, 1e-4)
            lam[idx[~acc]] = np.minimum(lam[idx[~acc]] * 4.0, 10.0)
            iters[idx] += 1
        pe = np.linalg.norm(e[:, :3], axis=1)
        oe = np.linalg.norm(e[:, 3:], axis=1)
        return q, pe, oe, iters


def resolved_rate_step(
    arm: SerialArm, q: object, twist: object, dt: float, *, damping: float = 0.01
) -> np.ndarray:
    """One Cartesian teleoperation step.

    Joint angles ``(n,)`` after moving the tool with ``twist (6,)`` (v m/s, omega rad/s in the
    base frame) for ``dt`` s, by damped least squares, clipped to the joint limits.
    """
    qa, _ = arm._q(q)
    tw = as_array(twist, "twist", shape=(6,))
    dt = check_positive(dt, "dt")
    jac = arm.jacobian(qa[0])
    jjt = jac @ jac.T + damping**2 * np.eye(6)
    dq = jac.T @ np.linalg.solve(jjt, tw * dt)
    return np.clip(qa[0] + dq, arm.limits[:, 0], arm.limits[:, 1])


def reachability_map(
    arm: SerialArm,
    *,
    resolution: float = 0.05,
    n_samples: int = 200_000,
    seed: int | np.random.Generator = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Sampled reachable workspace.

    Counts ``(X, Y, Z)`` of tool positions from uniform random joint angles within the limits,
    on voxels of ``resolution`` m; returns ``(counts, lower corner (3,) m)``.

    A voxel with count 0 was not reached by any sample.
    """
    res = check_positive(resolution, "resolution")
    rng = make_rng(seed)
    lim = arm.limits
    pts = []
    for k in range(0, int(n_samples), 20_000):
        m = min(20_000, int(n_samples) - k)
        q = lim[:, 0] + rng.random((m, arm.n_joints)) * (lim[:, 1] - lim[:, 0])
        pts.append(arm.fk(q)[:, :3, 3])
    p = np.concatenate(pts)
    lo = np.floor(p.min(0) / res) * res
    idx = np.floor((p - lo) / res).astype(np.int64)
    shape = idx.max(0) + 1
    counts = np.zeros(shape, dtype=np.int64)
    np.add.at(counts, (idx[:, 0], idx[:, 1], idx[:, 2]), 1)
    return counts, lo


def panda_arm() -> SerialArm:
    """A 7-DoF arm like the course robot's mobile-manipulator arm.

    The Franka Emika Panda's published modified-DH parameters and joint limits, flange 0.107 m
    beyond joint 7.
    """
    dh = np.array(
        [
            [0.0, 0.0, 0.333, 0.0],
            [0.0, -np.pi / 2, 0.0, 0.0],
            [0.0, np.pi / 2, 0.316, 0.0],
            [0.0825, np.pi / 2, 0.0, 0.0],
            [-0.0825, -np.pi / 2, 0.384, 0.0],
            [0.0, np.pi / 2, 0.0, 0.0],
            [0.088, np.pi / 2, 0.0, 0.0],
        ]
    )
    limits = np.array(
        [
            [-2.8973, 2.8973],
            [-1.7628, 1.7628],
            [-2.8973, 2.8973],
            [-3.0718, -0.0698],
            [-2.8973, 2.8973],
            [-0.0175, 3.7525],
            [-2.8973, 2.8973],
        ]
    )
    return SerialArm.from_dh(dh, limits, modified=True, tool=_tf(trans=[0, 0, 0.107]))


def planar_arm(lengths: object = (0.4, 0.3, 0.15), limits: object | None = None) -> SerialArm:
    """A planar arm of revolute joints about z with link ``lengths (n,)`` m along x."""
    ln = as_array(lengths, "lengths", shape=(None,))
    if len(ln) == 0 or np.any(ln <= 0):
        raise InvalidInputError(f"lengths: expected positive link lengths, got {ln}")
    n = len(ln)
    dh = np.stack([ln, np.zeros(n), np.zeros(n), np.zeros(n)], 1)
    lim = np.tile([-np.pi, np.pi], (n, 1)) if limits is None else limits
    return SerialArm.from_dh(dh, lim)


def planar_ik(lengths: object, x: float, y: float, phi: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form IK of a planar 3-link arm.

    For tool position ``(x, y)`` m and heading ``phi`` rad: both elbow solutions ``q (2, 3)``
    (elbow down, elbow up) and a ``valid (2,)`` mask (False when the wrist point is out of
    reach).
    """
    l1, l2, l3 = as_array(lengths, "lengths", shape=(3,))
    wx, wy = x - l3 * np.cos(phi), y - l3 * np.sin(phi)
    c2 = (wx**2 + wy**2 - l1**2 - l2**2) / (2 * l1 * l2)
    valid = np.full(2, -1 - 1e-12 <= c2 <= 1 + 1e-12)
    c2 = float(np.clip(c2, -1, 1))
    out = np.zeros((2, 3))
    for k, sgn in enumerate((1.0, -1.0)):
        q2 = sgn * np.arccos(c2)
        q1 = np.arctan2(wy, wx) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        q3 = phi - q1 - q2
        out[k] = np.angle(np.exp(1j * np.array([q1, q2, q3])))
    return out, valid
