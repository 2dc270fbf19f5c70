"""FMA frames: every status code, characteristic counts, temperature bytes, tare, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from robopercept.errors import InvalidInputError, SensorError, ShapeError
from robopercept.sensors.fma import FmaTransfer, decode_frames, encode_frames


def _frame(status: int, count: int, extra: bytes = b"") -> bytes:
    return bytes([(status << 6) | (count >> 8), count & 0xFF]) + extra


def test_datasheet_options_and_part_numbers() -> None:
    a, c = FmaTransfer.option("A"), FmaTransfer.option("C")
    assert (a.count_min, a.count_max) == (1638, 14746)  # 10 % / 90 % of 2^14
    assert (c.count_min, c.count_max) == (3277, 13107)  # 20 % / 80 %
    p = FmaTransfer.from_part_number("FMAMSDXX005WC2C3")
    assert (p.force_range, p.count_min, p.count_max) == (5.0, 3277, 13107)
    assert FmaTransfer.from_part_number("FMAMSDXX025WCSC3").force_range == 25.0
    with pytest.raises(InvalidInputError, match="not an FMA part number"):
        FmaTransfer.from_part_number("HSCDANN005PG2A3")


@pytest.mark.parametrize(
    ("count", "newtons"),
    [
        (0, 5.0 * (0 - 3277) / 9830),
        (3277, 0.0),
        (8192, 5.0 * (8192 - 3277) / 9830),  # mid-scale: 2.5 N + 0.0015 N
        (13107, 5.0),
        (16383, 5.0 * (16383 - 3277) / 9830),
    ],
)
def test_counts_to_newtons_hand_computed(count: int, newtons: float) -> None:
    r = decode_frames(_frame(0, count))
    assert r.count[0] == count
    assert r.force[0] == pytest.approx(newtons, abs=1e-12)
    assert r.temperature is None


def test_every_status_code() -> None:
    frames = b"".join(_frame(s, 5000) for s in range(4))
    with pytest.raises(SensorError, match=r"frame 1 reports command mode"):
        decode_frames(frames)
    r = decode_frames(frames, on_fault="count")
    assert r.status.tolist() == [0, 1, 2, 3]
    assert r.stale.tolist() == [False, False, True, False]
    assert r.n_faults == 2
    f = FmaTransfer().newtons(5000)
    assert r.force[0] == pytest.approx(f) and r.force[2] == pytest.approx(
        f
    )  # stale keeps its value
    assert np.isnan(r.force[1]) and np.isnan(r.force[3])
    with pytest.raises(SensorError, match="diagnostic fault"):
        decode_frames(_frame(3, 100))


def test_temperature_bytes() -> None:
    # 8-bit: T = b * 200 / 255 - 50 ; 11-bit: T = t11 * 200 / 2047 - 50
    r3 = decode_frames(_frame(0, 3277, bytes([95])), frame_bytes=3)
    assert r3.temperature[0] == pytest.approx(95 * 200 / 255 - 50)
    t11 = 760  # 24.26 deg C
    r4 = decode_frames(_frame(0, 3277, bytes([t11 >> 3, (t11 & 7) << 5])), frame_bytes=4)
    assert r4.temperature[0] == pytest.approx(t11 * 200 / 2047 - 50)
    assert r4.force[0] == 0.0


def test_truncated_and_malformed_frames() -> None:
    with pytest.raises(SensorError, match="truncated"):
        decode_frames(b"\x12")
    with pytest.raises(SensorError, match="5 byte"):
        decode_frames(b"\x00" * 5)  # not a whole number of 2-byte frames
    with pytest.raises(SensorError, match="truncated"):
        decode_frames(np.zeros((3, 1), np.uint8))
    with pytest.raises(ShapeError):
        decode_frames(np.zeros((3, 5), np.uint8))
    with pytest.raises(InvalidInputError, match="uint8"):
        decode_frames(np.array([[300, 1]]))
    with pytest.raises(InvalidInputError, match="on_fault"):
        decode_frames(_frame(0, 1), on_fault="ignore")  # type: ignore[arg-type]


def test_batched_equals_scalar() -> None:
    rng = np.random.default_rng(3)
    frames = rng.integers(0, 256, size=(500, 4), dtype=np.uint8)
    batch = decode_frames(frames, on_fault="count")
    for i in range(0, 500, 7):
        one = decode_frames(frames[i].tobytes(), on_fault="count", frame_bytes=4)
        assert one.count[0] == batch.count[i] and one.status[0] == batch.status[i]
        np.testing.assert_equal(one.force[0], batch.force[i])
        assert one.temperature[0] == batch.temperature[i]


@given(
    st.lists(st.integers(0, 16383), min_size=1, max_size=50),
    st.lists(st.integers(0, 3), min_size=1, max_size=50),
)
def test_encode_decode_round_trip(counts: list[int], status: list[int]) -> None:
    n = min(len(counts), len(status))
    fr = encode_frames(count=np.array(counts[:n]), status=np.array(status[:n]), temperature=25.0)
    r = decode_frames(fr, on_fault="count")
    assert r.count.tolist() == counts[:n] and r.status.tolist() == status[:n]
    assert np.all(np.abs(r.temperature - 25.0) <= 200 / 2047 / 2 + 1e-9)


def test_tare_recovers_the_real_zero() -> None:
    # the seed's sensor sat at ~15 % of 2^14 with nothing touching it (datasheet: 20 %)
    rng = np.random.default_rng(0)
    tf = FmaTransfer()
    true_zero = 0.15 * 2**14
    counts = np.rint(true_zero + rng.normal(0, 3, 200)).astype(int)
    assert tf.newtons(counts).mean() == pytest.approx(-0.4167, abs=2e-3)  # untared: -0.42 N
    tared = tf.tared(counts)
    assert abs(tared.zero - true_zero) <= 1.0
    assert abs(tared.newtons(counts).mean()) < 1e-3
    assert tared.newtons_per_count == tf.newtons_per_count  # tare shifts, never rescales
    pressed = np.concatenate([counts[:100], counts[100:] + 2000])
    with pytest.raises(SensorError, match="touched while taring"):
        tf.tared(pressed)
    with pytest.raises(InvalidInputError):
        tf.tared([1, 2])


def test_transfer_validation() -> None:
    with pytest.raises(InvalidInputError):
        FmaTransfer(count_min=5000, count_max=4000)
    with pytest.raises(InvalidInputError):
        FmaTransfer(force_range=-1)
    assert FmaTransfer().counts(100.0) == 16383  # saturates
