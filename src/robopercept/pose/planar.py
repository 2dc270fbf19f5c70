"""Pose of a planar object from its image points: IPPE, both solutions, LM refinement.

IPPE (Collins & Bartoli 2014, OpenCV's ``SOLVEPNP_IPPE``) returns the two poses a plane's
image admits; for a small or distant face their reprojection errors can be close (the tilt
flip). :func:`planar_pose` keeps both, picks the one nearer a ``prior`` rotation when given
(else the lower error), refines it with Levenberg-Marquardt and reports a covariance of the
right perturbation ``camera_T_object @ exp(xi)`` from the Jacobian at the image noise
``sigma_px``. :func:`rectangle_pose` adds the corner correspondence of a rectangle seen as four
image corners of unknown order (the four cyclic shifts; the 180-degree twin of a rectangle is
the same shape, so its pose is only defined up to that symmetry).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.core.status import Status
from robopercept.geometry import SE3, SO3

__all__ = ["PnPResult", "planar_pose", "rectangle_corners", "rectangle_pose"]


@dataclass(frozen=True)
class PnPResult:
    """A pose estimate ``camera_T_object`` with its quality.

    ``cov (6, 6)``: right-perturbation covariance over (x, y, z, rx, ry, rz) (m, rad);
    ``rms_px``: reprojection RMS; ``alternative``/``alternative_rms_px``: IPPE's other
    solution (None when there was one); ``status``: ``ok``, ``questionable`` (the two
    solutions fit about equally and no prior chose), ``degenerate`` (collinear or tiny
    image points) or ``failed``.
    """

    camera_T_object: SE3
    cov: np.ndarray
    rms_px: float
    status: Status
    alternative: SE3 | None = None
    alternative_rms_px: float = float("nan")

    @property
    def ok(self) -> bool:
        """True when the estimate may be used."""
        return self.status.usable


def rectangle_corners(size: tuple[float, float]) -> np.ndarray:
    """Object points ``(4, 3)`` of a ``size`` = (width, height) m rectangle in its own frame.

    Centred, x along the width, y along the height, z = 0 the plane: (-w/2, -h/2), (w/2, -h/2),
    (w/2, h/2), (-w/2, h/2), clockwise in the image when z points away from the camera (into
    the object, for a face seen from outside), as a camera's own axes.
    """
    w, h = (float(v) / 2 for v in size)
    return np.array([[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]])


def _jacobian(T: SE3, obj: np.ndarray, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Projections ``(N, 2)`` and d uv / d xi ``(2N, 6)`` of the right perturbation."""
    R = T.rotation.matrix
    pc = T.act(obj)
    uv, _, Jp = camera.project_jacobian(pc)
    dp = np.zeros((len(obj), 3, 6))
    dp[:, :, :3] = R
    skew = np.zeros((len(obj), 3, 3))
    skew[:, 0, 1], skew[:, 0, 2] = -obj[:, 2], obj[:, 1]
    skew[:, 1, 0], skew[:, 1, 2] = obj[:, 2], -obj[:, 0]
    skew[:, 2, 0], skew[:, 2, 1] = -obj[:, 1], obj[:, 0]
    dp[:, :, 3:] = -R @ skew
    return uv, (Jp @ dp).reshape(-1, 6)


def _rms(T: SE3, obj: np.ndarray, uv: np.ndarray, camera: PinholeCamera) -> float:
    p, _ = camera.project(T.act(obj))
    return float(np.sqrt(np.mean(np.sum((p - uv) ** 2, axis=1))))


def _angle(a: SO3, b: SO3) -> float:
    return float(np.linalg.norm((a.inverse() @ b).log()))


def _check(obj: np.ndarray, uv: np.ndarray) -> None:
    if obj.ndim != 2 or obj.shape[1] != 3 or uv.shape != (len(obj), 2) or len(obj) < 4:
        raise InvalidInputError(
            f"planar_pose: expected object (N, 3) and image (N, 2) points, N >= 4; got "
            f"{obj.shape} and {uv.shape}"
        )
    if not (np.all(np.isfinite(obj)) and np.all(np.isfinite(uv))):
        raise InvalidInputError("planar_pose: points contain NaN or Inf")
    if np.abs(obj[:, 2]).max() > 1e-9 * max(1.0, np.abs(obj).max()):
        raise InvalidInputError("planar_pose: object points must lie on z = 0")


def _ippe(obj: np.ndarray, uv: np.ndarray, camera: PinholeCamera) -> list[tuple[SE3, float]]:
    """IPPE's solutions with their reprojection RMS (px), best first."""
    import cv2

    n, rvecs, tvecs, _ = cv2.solvePnPGeneric(
        obj, uv, camera.K, camera.dist, flags=cv2.SOLVEPNP_IPPE
    )
    sols = [SE3.from_rt(r, t) for r, t in zip(rvecs[:n], tvecs[:n], strict=True)]
    return sorted(((T, _rms(T, obj, uv, camera)) for T in sols), key=lambda c: c[1])


def _finish(
    T: SE3,
    obj: np.ndarray,
    uv: np.ndarray,
    camera: PinholeCamera,
    sigma_px: float,
    other: tuple[SE3, float] | None,
    ambiguous: bool,
    refine: bool,
) -> PnPResult:
    """Refine ``T`` (LM), then its covariance and status."""
    import cv2

    if refine:
        # rvec/tvec as (3, 1): OpenCV 5.1 returns (3,) starting values unrefined (measured:
        # until this fix no planar pose was refined at all)
        r, t = cv2.solvePnPRefineLM(
            obj,
            uv,
            camera.K,
            camera.dist,
            T.rotation.log().reshape(3, 1),
            T.translation.reshape(3, 1).copy(),
        )
        T = SE3.from_rt(r.ravel(), t.ravel())
    rms = _rms(T, obj, uv, camera)
    _, J = _jacobian(T, obj, camera)
    JtJ = J.T @ J
    alt, alt_rms = other if other is not None else (None, float("nan"))
    if np.linalg.cond(JtJ) > 1e14:
        return PnPResult(T, np.full((6, 6), np.nan), rms, Status.DEGENERATE, alt, alt_rms)
    cov = sigma_px**2 * np.linalg.inv(JtJ)
    status = Status.QUESTIONABLE if ambiguous else Status.OK
    return PnPResult(T, 0.5 * (cov + cov.T), rms, status, alt, alt_rms)


def _degenerate(uv: np.ndarray) -> bool:
    """All image points on a line (or one point)."""
    return bool(np.linalg.svd(uv - uv.mean(0), compute_uv=False)[-1] < 1.0)


def planar_pose(
    object_points: np.ndarray,
    image_uv: np.ndarray,
    camera: PinholeCamera,
    *,
    prior: SO3 | None = None,
    sigma_px: float = 0.5,
    refine: bool = True,
) -> PnPResult:
    """``camera_T_object`` of coplanar ``object_points (N, 3)`` (z = 0) seen at ``image_uv (N, 2)``.

    Parameters
    ----------
    object_points : (N, 3) array
        Points of the object's plane z = 0, m; N >= 4.
    image_uv : (N, 2) array
        Their (distorted) pixels.
    camera : PinholeCamera
        Intrinsics and distortion.
    prior : SO3, optional
        An expected ``camera_R_object`` (e.g. from the arm's kinematics): of IPPE's two
        solutions the one nearer to it is kept.
    sigma_px : float
        Image-point noise for the covariance, px.
    refine : bool
        Levenberg-Marquardt refinement of the chosen solution.
    """
    obj = np.asarray(object_points, np.float64)
    uv = np.asarray(image_uv, np.float64)
    _check(obj, uv)
    nan6 = np.full((6, 6), np.nan)
    if _degenerate(uv):
        return PnPResult(SE3(), nan6, float("nan"), Status.DEGENERATE)
    sols = _ippe(obj, uv, camera)
    if not sols:
        return PnPResult(SE3(), nan6, float("nan"), Status.FAILED)
    if prior is not None:
        sols.sort(key=lambda c: _angle(prior, c[0].rotation))
    other = sols[1] if len(sols) > 1 else None
    ambiguous = prior is None and other is not None and other[1] < 1.5 * sols[0][1] + 0.1
    return _finish(sols[0][0], obj, uv, camera, sigma_px, other, ambiguous, refine)


def rectangle_pose(
    corners_uv: np.ndarray,
    size: tuple[float, float],
    camera: PinholeCamera,
    *,
    prior: SO3 | None = None,
    sigma_px: float = 0.5,
    fit_px: float = 1.5,
) -> PnPResult:
    """``camera_T_face`` of a ``size`` = (width, height) m rectangle from its 4 image corners.

    The corners may come in any cyclic order (e.g. clockwise from the top-left,
    :func:`robopercept.vision.polygon.quad_from_mask`). Every cyclic assignment and both IPPE
    solutions of each are candidates. A small face seen obliquely fits several of them (a
    25 x 15 mm end face can look like a 15 x 25 one tilted the other way; and a rectangle's
    180-degree twin fits exactly as well): with a ``prior`` the candidate nearest to it among
    those fitting within ``fit_px`` px (and 2x) of the best is kept, else the best fit (of
    twins, the one whose x axis points more to the image's right), ``questionable`` when a
    candidate of another orientation (> 10 deg away, twins aside) fits within 1.5x.
    The face frame is :func:`rectangle_corners`'.
    """
    uv = np.asarray(corners_uv, np.float64)
    if uv.shape != (4, 2):
        raise InvalidInputError(f"corners_uv: expected (4, 2), got {uv.shape}")
    obj = rectangle_corners(size)
    nan6 = np.full((6, 6), np.nan)
    if not np.all(np.isfinite(uv)) or _degenerate(uv):
        return PnPResult(SE3(), nan6, float("nan"), Status.DEGENERATE)
    cands = [(sh, T, e) for sh in range(4) for T, e in _ippe(np.roll(obj, sh, axis=0), uv, camera)]
    if not cands:
        return PnPResult(SE3(), nan6, float("nan"), Status.FAILED)
    best_e = min(c[2] for c in cands)
    twin = SO3.exp([0.0, 0.0, np.pi])

    def same(a: SO3, b: SO3) -> bool:
        return min(_angle(a, b), _angle(a @ twin, b)) < np.deg2rad(10)

    if prior is not None:
        fit = [c for c in cands if c[2] <= max(2 * best_e, best_e + fit_px)]
        pick = min(
            fit,
            key=lambda c: min(_angle(prior, c[1].rotation), _angle(prior @ twin, c[1].rotation)),
        )
        T = pick[1]
        if _angle(prior, T.rotation) > _angle(prior @ twin, T.rotation):
            twins = [
                c for c in cands if c[0] == (pick[0] + 2) % 4 and same(c[1].rotation, T.rotation)
            ]
            pick = twins[0] if twins else pick
        ambiguous = False
    else:
        top = [c for c in cands if c[2] <= best_e + max(1e-6, 0.05 * best_e)]
        pick = max(top, key=lambda c: float(c[1].rotation.matrix[0, 0]))
        ambiguous = any(
            c[2] < 1.5 * best_e + 0.1 and not same(c[1].rotation, pick[1].rotation) for c in cands
        )
    rivals = [c for c in cands if not same(c[1].rotation, pick[1].rotation)]
    other = min(rivals, key=lambda c: c[2])[1:] if rivals else None
    return _finish(
        pick[1], np.roll(obj, pick[0], axis=0), uv, camera, sigma_px, other, ambiguous, True
    )
