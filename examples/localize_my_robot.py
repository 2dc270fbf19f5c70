"""EKF-SLAM (or FastSLAM 2.0) on a range-bearing log, scored against its truth.

    python examples/localize_my_robot.py path/to/MRCLAM_Dataset1 --robot 1 --method ekf-slam

Without a log it simulates 300 steps of the office world (odometry, landmark sightings, truth).
"""

from __future__ import annotations

import argparse
import tempfile

from robopercept.eval.trajectory import absolute_trajectory_error
from robopercept.io.datasets.mrclam import load_mrclam
from robopercept.io.datasets.simulated import slamlog_from_simulated
from robopercept.sim.run import simulate
from robopercept.slam.run import run_slam


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", nargs="?", help="an MRCLAM dataset folder")
    ap.add_argument("--robot", type=int, default=1)
    ap.add_argument("--method", default="ekf-slam", help="ekf-slam, fastslam2, ekf-loc, mcl, ...")
    ap.add_argument("--steps", type=int, default=300, help="steps of the simulated default run")
    args = ap.parse_args()
    if args.log is None:
        run = simulate("office", tempfile.mkdtemp(), steps=args.steps, seed=0)
        log = slamlog_from_simulated(run.out)
    else:
        log = load_mrclam(args.log, args.robot)
    res = run_slam(log, method=args.method, seed=0)
    dr = log.dead_reckoning()
    ate = absolute_trajectory_error(res.trajectory, log.truth, align="rigid").rmse
    ate_dr = absolute_trajectory_error(dr, log.truth, align="rigid").rmse
    print(
        f"{log.name}: {len(log.stamp)} steps, {len(log.meas_id)} sightings, {len(res.landmarks)} landmarks mapped"
    )
    print(f"{args.method} ATE {ate:.3f} m (dead reckoning {ate_dr:.3f} m); status {res.status}")


if __name__ == "__main__":
    main()
