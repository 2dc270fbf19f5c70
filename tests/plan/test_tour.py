"""Visit order: nearest neighbour + 2-opt against brute force on small instances."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.plan.tour import order_visits, tour_length


@pytest.mark.parametrize("seed", range(20))
def test_two_opt_tours_are_near_the_brute_force_optimum(seed):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 10, (8, 2))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    order = order_visits(d)
    assert sorted(order.tolist()) == list(range(1, 8))
    best = min(tour_length(d, np.array(p)) for p in itertools.permutations(range(1, 8)))
    assert tour_length(d, order) <= 1.10 * best


def test_two_opt_median_gap_and_unreachable_places():
    gaps = []
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        pts = rng.uniform(0, 10, (7, 2))
        d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        best = min(tour_length(d, np.array(p)) for p in itertools.permutations(range(1, 7)))
        gaps.append(tour_length(d, order_visits(d)) / best)
    assert np.median(gaps) <= 1.001  # optimal on most instances
    d = np.array([[0, 1, np.inf], [1, 0, np.inf], [np.inf, np.inf, 0.0]])
    assert order_visits(d).tolist() == [1]  # place 2 cannot be reached
    with pytest.raises(InvalidInputError, match="square"):
        order_visits(np.zeros((2, 3)))
    with pytest.raises(InvalidInputError, match="NaN"):
        order_visits(np.array([[0, np.nan], [np.nan, 0]]))
