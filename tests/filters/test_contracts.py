"""Every stateful filter passes the filter contract (robopercept.testing.check_filter)."""

from __future__ import annotations

import pytest

from robopercept.filters import ExtendedKalmanFilter, KalmanFilter, UnscentedKalmanFilter
from robopercept.testing import check_filter


def test_kalman_filter_contract() -> None:
    check_filter(
        KalmanFilter, lambda f, F, Q: f.predict(F, Q), lambda f, z, H, R: f.update(z, H, R)
    )


def test_extended_kalman_filter_contract() -> None:
    check_filter(
        ExtendedKalmanFilter,
        lambda f, F, Q: f.predict(lambda x: F @ x, F, Q),
        lambda f, z, H, R: f.update(z, lambda x: H @ x, H, R),
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_unscented_kalman_filter_contract(seed: int) -> None:
    check_filter(
        UnscentedKalmanFilter,
        lambda f, F, Q: f.predict(lambda s: s @ F.T, Q),
        lambda f, z, H, R: f.update(z, lambda s: s @ H.T, R),
        seed=seed,
    )
