"""Standard deviations of calibrated intrinsics from the analytic projection Jacobians.

Gauss–Newton covariance at the optimum: ``sigma² (J^T J)^-1`` over intrinsics and every view's
pose, with the poses eliminated by the Schur complement (one 6x6 block per view), ``sigma²``
the residual variance ``|r|² / (2K - P)``. The same quantity as OpenCV's
``stdDeviationsIntrinsics`` of ``calibrateCameraExtended`` (tested), for any camera model with
``project_jacobians`` (``cv2.fisheye.calibrate`` returns none).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robopercept.geometry import SE3

__all__ = ["intrinsics_std"]


def _skew(v: np.ndarray) -> np.ndarray:
    S = np.zeros((len(v), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return S


def intrinsics_std(
    camera: object,
    camera_T_board: Sequence[SE3],
    object_points: np.ndarray,
    image_points: Sequence[np.ndarray],
    fixed: Sequence[str] = (),
) -> dict[str, float]:
    """``{name: std}`` for each of ``camera.intrinsic_names`` not in ``fixed`` (fixed ones: 0).

    ``object_points (K, 3)`` m in the board frame, ``image_points`` one ``(K, 2)`` px array per
    view, ``camera_T_board`` the calibrated poses. NaN when the problem is singular.
    """
    names = list(camera.intrinsic_names)  # type: ignore[attr-defined]
    free = [i for i, n in enumerate(names) if n not in fixed]
    P = len(free)
    A = np.zeros((P, P))
    rss, n_res = 0.0, 0
    for T, uv in zip(camera_T_board, image_points, strict=True):
        X = T.rotation.act(object_points)
        proj, _, Jp, Ji = camera.project_jacobians(X + T.translation)  # type: ignore[attr-defined]
        r = (np.asarray(uv) - proj).ravel()
        rss += float(r @ r)
        n_res += len(r)
        Jint = Ji[:, :, free].reshape(-1, P)
        dpose = np.concatenate([-_skew(X), np.broadcast_to(np.eye(3), (len(X), 3, 3))], axis=2)
        Jpose = (Jp @ dpose).reshape(-1, 6)
        B = Jint.T @ Jpose
        C = Jpose.T @ Jpose
        try:
            A += Jint.T @ Jint - B @ np.linalg.solve(C, B.T)
        except np.linalg.LinAlgError:
            return {n: float("nan") for n in names}
    dof = n_res - P - 6 * len(image_points)
    sigma2 = rss / max(dof, 1)
    try:
        cov = sigma2 * np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return {n: float("nan") for n in names}
    std = dict.fromkeys(names, 0.0)
    for k, i in enumerate(free):
        std[names[i]] = float(np.sqrt(max(cov[k, k], 0.0)))
    return std
