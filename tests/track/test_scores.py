import numpy as np
import pytest

from robopercept.core.errors import InvalidInputError
from robopercept.track.scores import ScoreQuantiles


def test_exact_below_capacity_and_invariant_to_increasing_maps():
    rng = np.random.default_rng(0)
    s = rng.gamma(2.0, 30.0, 500)  # MOT15-like unnormalised scores
    q = ScoreQuantiles(s)
    x = rng.gamma(2.0, 30.0, 200)
    exact = (s[None, :] <= x[:, None]).mean(1)
    assert np.array_equal(q(x), exact)
    assert np.array_equal(ScoreQuantiles(np.log(s) * 3 - 7)(np.log(x) * 3 - 7), exact)
    assert q(np.array([s.max()]))[0] == 1.0 and q(np.array([s.min() - 1]))[0] == 0.0


def test_bounded_sketch_stays_close_to_the_exact_distribution():
    rng = np.random.default_rng(1)
    q = ScoreQuantiles(capacity=512)
    seen = []
    for _ in range(400):  # streamed in frames, as the tracker does
        f = rng.normal(0, 1, 250)
        q.update(f)
        seen.append(f)
    seen = np.concatenate(seen)
    x = np.linspace(-3, 3, 101)
    exact = (seen[None, :] <= x[:, None]).mean(1)
    assert len(q._v) <= 512 and q.count == len(seen)
    assert np.abs(q(x) - exact).max() < 0.01


def test_bad_scores():
    with pytest.raises(InvalidInputError, match="finite"):
        ScoreQuantiles(np.array([0.5, np.nan]))
    with pytest.raises(InvalidInputError, match="empty"):
        ScoreQuantiles(np.zeros(0))
    assert ScoreQuantiles()(np.array([3.0]))[0] == 1.0  # nothing seen yet: all confident
