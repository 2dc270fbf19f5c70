"""The Jenga arm's perception in the loop: tracking a rendered approach, and PBVS through it.

:func:`track_approach` runs :class:`~robopercept.pose.tracking.ModelTracker` over an
:class:`~robopercept.sim.datasets.jenga_approach.ApproachSequence` from a perturbed initial
pose and scores it against the truth. :func:`servo_approach` closes the loop: each step renders
the camera's view at its current pose, the tracker (not the truth) measures the target, the
PBVS law (:func:`~robopercept.pose.servo.pbvs`) gives a camera velocity, and the camera moves;
the result is scored by the true final pose against the pre-push goal.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.eval.tracking import TrackingScore, pose_error, score_tracking
from robopercept.geometry import SE3
from robopercept.pose.servo import integrate, pbvs
from robopercept.pose.tracking import ModelTracker, TrackerConfig, TrackResult
from robopercept.sim.datasets.jenga_approach import ApproachSequence

__all__ = ["ServoRun", "TrackedApproach", "perturb", "servo_approach", "track_approach"]


def perturb(pose: SE3, rng: np.random.Generator, sigma_m: float, sigma_deg: float) -> SE3:
    """``pose @ exp(xi)``: an error of ``sigma_m`` / ``sigma_deg`` per axis about the object."""
    xi = np.r_[rng.normal(0, sigma_m, 3), rng.normal(0, np.deg2rad(sigma_deg), 3)]
    return pose @ SE3.exp(xi)


def _tracker(seq: ApproachSequence, levels: int, config: TrackerConfig | None) -> ModelTracker:
    return ModelTracker(seq.model(levels), seq.camera, config, occluders=seq.occluders(levels))


@dataclass(frozen=True)
class TrackedApproach:
    """A tracked sequence: per-frame results, their score and the tracker's time per frame (s)."""

    results: list[TrackResult]
    score: TrackingScore
    seconds: np.ndarray


def track_approach(
    seq: ApproachSequence,
    *,
    levels: int = 3,
    config: TrackerConfig | None = None,
    init_sigma: tuple[float, float] = (0.002, 1.0),
    seed: int = 0,
    images: list[np.ndarray] | None = None,
) -> TrackedApproach:
    """Track ``seq`` from its truth at frame 0 perturbed by ``init_sigma`` (m, deg per axis).

    ``levels``: the tracked model is every block within that many levels of the target (the
    next two levels beyond are occluders). ``images``: pre-rendered frames (else rendered).
    """
    if images is not None and len(images) != len(seq):
        raise InvalidInputError(f"images: {len(images)} for a sequence of {len(seq)} frames")
    rng = np.random.default_rng(seed)
    trk = _tracker(seq, levels, config)
    T0 = perturb(seq.camera_T_target(0), rng, *init_sigma)
    results, secs = [], []
    for k in range(len(seq)):
        img = images[k] if images is not None else seq.image(k)
        t = time.perf_counter()
        r = trk.init(img, T0) if k == 0 else trk.track(img)
        secs.append(time.perf_counter() - t)
        results.append(r)
    score = score_tracking(
        [r.camera_T_object for r in results],
        [seq.camera_T_target(k) for k in range(len(seq))],
        [r.lost for r in results],
        [r.reinitialised for r in results],
    )
    return TrackedApproach(results, score, np.array(secs))


@dataclass(frozen=True)
class ServoRun:
    """A closed-loop approach: true camera poses, the final true error to the goal, status.

    ``error_m``/``error_rad``: the true final camera pose against the pre-push goal;
    ``converged``: the PBVS law (on the tracker's measurement) declared convergence;
    ``lost_steps``: steps the tracker reported lost (the camera holds still on those).
    """

    world_T_camera: list[SE3]
    error_m: float
    error_rad: float
    converged: bool
    steps: int
    lost_steps: int


def servo_approach(
    seq: ApproachSequence,
    start: SE3,
    *,
    levels: int = 3,
    config: TrackerConfig | None = None,
    init_sigma: tuple[float, float] = (0.001, 0.5),
    gain: float = 1.0,
    dt: float = 0.25,
    v_max: float = 0.08,
    w_max: float = 0.5,
    max_steps: int = 60,
    seed: int = 0,
) -> ServoRun:
    """Servo the camera from ``start`` (``world_T_camera``) to ``seq.goal`` with the tracker.

    The tracker starts from the true target pose at ``start`` perturbed by ``init_sigma``
    (m, deg; the tower fit's accuracy), each step renders the view with sensor noise and
    moves the camera by the PBVS velocity for ``dt`` s.
    """
    rng = np.random.default_rng(seed)
    trk = _tracker(seq, levels, config)
    desired = seq.goal.inverse() @ seq.world_T_target  # goal camera_T_target
    pose = start
    path = [pose]
    truth0 = pose.inverse() @ seq.world_T_target
    res = trk.init(seq.render_at(pose, key=10_000), perturb(truth0, rng, *init_sigma))
    converged, lost, steps = False, 0, 0
    for step in range(max_steps):
        steps = step + 1
        if res.lost:
            lost += 1
        else:
            cmd = pbvs(res.camera_T_object, desired, gain=gain, v_max=v_max, w_max=w_max)
            if cmd.converged:
                converged = True
                break
            pose = integrate(pose, cmd, dt)
            path.append(pose)
        res = trk.track(seq.render_at(pose, key=10_001 + step))
    em, er = pose_error(pose, seq.goal)  # the camera's true pose against the goal
    return ServoRun(path, em, er, converged, steps, lost)
