"""Association scores and majority relabelling on hand-made labelings."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.errors import ShapeError
from robopercept.eval.association import association_scores, majority_ids

TRUTH = np.array([5, 5, 5, 7, 7, 9, 9, 9, 9])


def test_perfect_association_with_other_label_values() -> None:
    s = association_scores(np.array([0, 0, 0, 1, 1, 2, 2, 2, 2]), TRUTH)
    assert (s.purity, s.completeness, s.split, s.merged) == (1.0, 1.0, 0, 0)
    assert s.n_true == s.n_estimated == 3


def test_duplicates_and_merges_are_counted() -> None:
    # tree 9 split over labels 2 and 3; labels 0 holds trees 5 and 7
    est = np.array([0, 0, 0, 0, 0, 2, 2, 3, 3])
    s = association_scores(est, TRUTH)
    assert s.split == 1 and s.merged == 1 and s.n_estimated == 3
    assert s.purity == pytest.approx(7 / 9)  # label 0's minority (two 7s) is wrong
    assert s.completeness == pytest.approx(7 / 9)  # half of tree 9 is outside its main label
    ids = majority_ids(np.array([0, 2, 3, 4]), est, TRUTH)
    # label 0 -> 5; tree 9 is shared 2:2 between labels 2 and 3, only one keeps it
    assert ids[0] == 5 and ids[3] == -1 and sorted(ids[1:3].tolist()) == [-1, 9]


def test_unscored_and_bad_input() -> None:
    s = association_scores(np.array([-1, 0]), np.array([3, -1]))
    assert s.n_sightings == 0 and np.isnan(s.purity)
    with pytest.raises(ShapeError):
        association_scores(np.zeros(3), np.zeros(4))
