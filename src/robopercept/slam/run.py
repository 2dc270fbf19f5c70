"""One entry point for every estimator, with noise models chosen per data source."""

from __future__ import annotations

from typing import Any

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.slam._common import Progress
from robopercept.slam.ekf_slam import ekf_slam
from robopercept.slam.fastslam import fastslam
from robopercept.slam.localization import ekf_localization, monte_carlo_localization
from robopercept.slam.models import OdometryMotionModel, RangeBearingModel
from robopercept.slam.result import SlamResult

__all__ = ["METHODS", "default_models", "run_slam"]

METHODS = ("dead-reckoning", "ekf-loc", "mcl", "ekf-slam", "fastslam1", "fastslam2")


def default_models(log: SlamLog) -> tuple[OdometryMotionModel, RangeBearingModel, dict[str, Any]]:
    """Motion and sensor noise for the log's source, plus estimator options.

    * MRCLAM: odometry is *commanded* velocity, so most of the error is time-based
      (``time_var``); range errors have heavy tails (MAD 0.09-0.13 m, std 0.14-0.17 m against
      Vicon), hence ``sigma_range`` 0.25 m; bearing 0.03 rad.
    * Victoria Park: relative-pose odometry of 0.58 m steps, trees at 4.6-20.7 m.
    * Simulated runs: the simulator's own alpha and sensor sigmas (from ``meta``).
    """
    src = log.meta.get("source")
    if src == "mrclam":
        return (
            OdometryMotionModel((0.1, 0.01, 0.05, 0.01), (0.003, 5e-5, 0.003)),
            RangeBearingModel(0.25, 0.03),
            {},
        )
    if src == "victoria_park":
        return (
            OdometryMotionModel((0.05, 0.005, 0.05, 0.005)),
            RangeBearingModel(1.0, 0.035),
            {"init_sightings": 1},
        )
    if src == "simulated":
        alpha = tuple(log.meta.get("alpha") or (0.05, 0.01, 0.02, 0.01))
        ls = log.meta.get("landmark_sensor") or {}
        return (
            OdometryMotionModel(alpha),  # type: ignore[arg-type]
            RangeBearingModel(
                float(ls.get("sigma_r", 0.05)), float(ls.get("sigma_b", np.deg2rad(1.0)))
            ),
            {},
        )
    return OdometryMotionModel(), RangeBearingModel(), {}


def run_slam(
    log: SlamLog,
    method: str = "fastslam2",
    n_particles: int = 100,
    known_association: bool = True,
    seed: int = 0,
    progress: Progress = None,
    **options: Any,
) -> SlamResult:
    """Run ``method`` (one of :data:`METHODS`) on ``log`` with :func:`default_models`."""
    if method not in METHODS:
        raise InvalidInputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    motion, sensor, extra = default_models(log)
    kw = {**extra, **options}
    if method == "dead-reckoning":
        from robopercept.types import Landmarks

        return SlamResult("dead-reckoning", log.dead_reckoning(), Landmarks.empty(), {})
    if method == "ekf-loc":
        kw.pop("init_sightings", None)
        return ekf_localization(log, motion=motion, sensor=sensor, progress=progress, **kw)
    if method == "mcl":
        kw.pop("init_sightings", None)
        return monte_carlo_localization(
            log,
            n_particles=n_particles,
            motion=motion,
            sensor=sensor,
            seed=seed,
            progress=progress,
            **kw,
        )
    if method == "ekf-slam":
        if not known_association:
            raise InvalidInputError(
                "ekf-slam: only known data association is implemented; use fastslam2"
            )
        return ekf_slam(log, motion=motion, sensor=sensor, progress=progress, **kw)
    return fastslam(
        log,
        version=1 if method == "fastslam1" else 2,
        n_particles=n_particles,
        known_association=known_association,
        motion=motion,
        sensor=sensor,
        seed=seed,
        progress=progress,
        **kw,
    )
