"""Constellation loop closure against known duplicates, and the robust least-squares loss."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from robopercept.errors import InvalidInputError
from robopercept.eval.trajectory import absolute_trajectory_error
from robopercept.io.datasets.simulated import slamlog_from_simulated
from robopercept.io.datasets.slamlog import SlamLog
from robopercept.sim.run import simulate
from robopercept.slam.loop_closure import close_loops, constellation_merges, proximity_merges
from robopercept.slam.result import SlamResult
from robopercept.slam.run import default_models
from robopercept.slam.smoothing import least_squares_slam
from robopercept.types import Landmarks


def _two_visits(twins: bool, seed: int = 0) -> tuple[SlamLog, np.ndarray, np.ndarray, dict]:
    """A park of 60 trees on a jittered 4 m grid; 30 of them seen in a first visit (t < 60 s),
    12 of those again in a second (t > 200 s) under new ids, mapped with the drift of a missed
    loop closure (8 deg, 6.7 m) plus 0.1 m noise. Without ``twins`` the second visit sees 12
    trees the first did not."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(10), np.arange(6)), -1).reshape(-1, 2) * 4.0
    trees = g + rng.uniform(-0.8, 0.8, g.shape)
    first = rng.choice(60, 30, replace=False)
    second = (
        first[:12] if twins else rng.choice(np.setdiff1d(np.arange(60), first), 12, replace=False)
    )
    th, t = np.radians(8.0), np.array([6.0, -3.0])
    Rm = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    drifted = trees[second] @ Rm.T + t + rng.normal(0, 0.1, (12, 2))
    # sightings: visit 1 at steps 0-58 (1 s apart), visit 2 at steps 200-222
    steps = np.concatenate([np.arange(30) * 2, 200 + np.arange(12) * 2])
    labels = np.concatenate([first, 1000 + np.arange(12)])
    n = 240
    log = SlamLog(
        "park",
        np.arange(n, dtype=float),
        np.zeros((n - 1, 3)),
        steps,
        labels,
        np.ones((42, 2)),
        np.zeros(3),
    )
    ids = np.concatenate([np.arange(60), 1000 + np.arange(12)])
    xy = np.vstack([trees, drifted])
    truth = {1000 + k: int(second[k]) for k in range(12)}
    return log, ids, xy, truth


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_duplicates_of_a_missed_loop_closure_are_found(seed: int) -> None:
    log, ids, xy, truth = _two_visits(True, seed)
    merges, _ = constellation_merges(log, log.meas_id, ids, xy)
    assert all(truth[a] == b for a, b in merges.items()), merges  # no wrong merge
    assert len(merges) >= 10, merges  # (all 12 here, the drifted ones within 0.5 m)


def test_hypothesis_cap_keeps_the_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the per-window hypotheses capped (dense maps), an evenly spread subset still finds
    the closure and nothing wrong."""
    import robopercept.slam.loop_closure as lc

    log, ids, xy, truth = _two_visits(True, 0)
    monkeypatch.setattr(lc, "_MAX_HYPOTHESES", 200)
    merges, _ = constellation_merges(log, log.meas_id, ids, xy)
    assert len(merges) >= 10 and all(truth[a] == b for a, b in merges.items()), merges


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_merges_when_the_second_visit_sees_other_trees(seed: int) -> None:
    log, ids, xy, _ = _two_visits(False, seed)
    merges, _ = constellation_merges(log, log.meas_id, ids, xy)
    assert len(merges) <= 1, merges  # with tol 0.7 one seed in six aliased 6 trees on this grid


def test_proximity_merges_join_only_close_landmarks_never_seen_together() -> None:
    # landmarks 0/1 are 0.3 m apart, seen at different steps: one tree twice; 2/3 are 0.3 m
    # apart but seen in one step: two trees; 4/5 are 0.8 m apart: two trees
    xy = np.array([[0, 0], [0.3, 0], [5, 0], [5.3, 0], [10, 0], [10.8, 0]], dtype=float)
    steps, labels = np.array([0, 5, 7, 7, 8, 9]), np.arange(6)
    log = SlamLog(
        "p", np.arange(10.0), np.zeros((9, 3)), steps, labels, np.ones((6, 2)), np.zeros(3)
    )
    assert proximity_merges(log, labels, np.arange(6), xy) == {0: 1}


def test_bad_labels_raise() -> None:
    log, ids, xy, _ = _two_visits(True)
    assert constellation_merges(log, np.full(len(log.meas_id), -1), ids, xy) == ({}, 0)
    with pytest.raises(InvalidInputError, match="association"):
        close_loops(
            log,
            init=SlamResult("fastslam2", log.dead_reckoning(), Landmarks.empty(), {}),
            motion=default_models(log)[0],
            sensor=default_models(log)[1],
        )
    with pytest.raises(InvalidInputError, match="labels"):
        constellation_merges(log, log.meas_id[:-1], ids, xy)
    with pytest.raises(InvalidInputError, match="xy"):
        constellation_merges(log, log.meas_id, ids, xy[:-1])


def test_huber_loss_resists_wrong_associations(tmp_path: Path) -> None:
    """5 % of the sightings given a wrong landmark: Huber keeps the trajectory near the clean
    solution, plain least squares is pulled away."""
    simulate("office", tmp_path, steps=600, seed=4)
    log = slamlog_from_simulated(tmp_path)
    mm, sm, _ = default_models(log)
    clean = least_squares_slam(log, motion=mm, sensor=sm, init=log.truth)
    rng = np.random.default_rng(0)
    ids = log.meas_id.copy()
    bad = rng.random(len(ids)) < 0.05
    ids[bad] = rng.choice(np.unique(log.meas_id), bad.sum())
    wrong = dataclasses.replace(log, meas_id=ids)
    l2 = least_squares_slam(wrong, motion=mm, sensor=sm, init=log.truth)
    hub = least_squares_slam(wrong, motion=mm, sensor=sm, init=log.truth, loss="huber")
    ate = [
        absolute_trajectory_error(r.trajectory, log.truth, "rigid").rmse for r in (clean, l2, hub)
    ]
    assert ate[2] < 0.5 * ate[1] and ate[2] < 2.0 * ate[0] + 0.01, ate
    w = hub.meta["sighting_weights"]
    assert np.median(w[bad[log.meas_id >= 0]]) < 0.5 < np.median(w[~bad[log.meas_id >= 0]])
    with pytest.raises(InvalidInputError, match="loss"):
        least_squares_slam(log, motion=mm, sensor=sm, loss="tukey")
