"""The BLE path end to end over bumble's virtual link: connect, subscribe, notify, drop, reconnect."""

from __future__ import annotations

import numpy as np
import pytest

from robopercept.errors import SensorError
from robopercept.sensors.fma import FmaTransfer, encode_frames
from robopercept.sensors.stream import BleStream

pytest.importorskip("bumble")
from robopercept.sensors.virtual_ble import VirtualBle

N = 2000


@pytest.fixture(scope="module")
def air():
    a = VirtualBle()
    yield a
    a.close()


def _profile() -> tuple[np.ndarray, np.ndarray]:
    force = 0.5 + 0.5 * np.sin(np.linspace(0, 6, N))
    return force, encode_frames(force, temperature=24.0)


def test_2000_notifications_in_order_none_lost(air) -> None:
    force, frames = _profile()
    sensor = air.sensor(frames, rate=1000.0, address="F0:F1:F2:F3:F4:10")
    s = BleStream(sensor.address, central=air.central(), idle_timeout=1.0)
    sensor.play()
    got = list(s)
    s.close()
    assert [r.seq for r in got] == list(range(N))
    assert s.dropped == 0 and s.reconnects == 0
    np.testing.assert_allclose([r.force for r in got], force, atol=FmaTransfer().newtons_per_count)
    assert got[-1].stamp == pytest.approx((N - 1) / 1000.0)  # the sensor's clock
    lat = np.array([r.received - sensor.sent[r.seq] for r in got])
    assert np.all(lat >= 0) and np.median(lat) < 0.01  # notify -> decoded reading


def test_forced_disconnect_is_detected_and_reconnected(air) -> None:
    _, frames = _profile()
    sensor = air.sensor(frames, rate=1000.0, address="F0:F1:F2:F3:F4:11")
    s = BleStream(sensor.address, central=air.central(), idle_timeout=1.0)
    sensor.play()
    got = []
    for r in s:
        got.append(r)
        if len(got) == 700:
            sensor.drop_link()
    s.close()
    seqs = [r.seq for r in got]
    assert seqs == sorted(seqs) and seqs[-1] == N - 1
    assert s.disconnects == 1 and s.reconnects == 1
    missed = N - len(got)
    assert missed > 0 and s.dropped == missed  # exactly the notifications it did not get


def test_unanswered_address_times_out(air) -> None:
    with pytest.raises(SensorError, match=r"did not answer within 0\.5 s"):
        BleStream("F0:00:00:00:00:99", central=air.central(), connect_timeout=0.5)
