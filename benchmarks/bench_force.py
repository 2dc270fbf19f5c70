"""FMA decoding of 10^6 frames (vectorised vs a per-frame Python loop, as the Arduino-side
drivers do it) and end-to-end BLE latency (notify -> decoded reading) through bumble's virtual
link at 100 Hz and 1 kHz."""

from __future__ import annotations

import time

import numpy as np

from robopercept.core.extras import available
from robopercept.sensors.fma import FmaTransfer, decode_frames, encode_frames


def per_frame_loop(frames: np.ndarray, tf: FmaTransfer) -> list[float]:
    """What a driver port does: one frame at a time in Python."""
    out = []
    zero, k = tf.zero, tf.newtons_per_count
    for b0, b1, _b2, _b3 in frames.tolist():
        status = b0 >> 6
        count = ((b0 & 0x3F) << 8) | b1
        out.append(float("nan") if status in (1, 3) else (count - zero) * k)
    return out


def bench_decode(n: int = 1_000_000) -> None:
    rng = np.random.default_rng(0)
    tf = FmaTransfer()
    frames = encode_frames(rng.uniform(0, 5, n), temperature=24.0)
    t = time.perf_counter()
    r = decode_frames(frames, transfer=tf, on_fault="count")
    ours = time.perf_counter() - t
    t = time.perf_counter()
    ref = per_frame_loop(frames, tf)
    loop = time.perf_counter() - t
    np.testing.assert_allclose(r.force, ref)
    print(f"decode {n:,} frames (4 bytes, with temperature)")
    print(f"  robopercept decode_frames  {ours * 1e3:9.1f} ms")
    print(f"  per-frame Python loop      {loop * 1e3:9.1f} ms   ratio {loop / ours:6.1f}x")


def bench_ble(rate: float, n: int) -> None:
    from robopercept.sensors.stream import BleStream
    from robopercept.sensors.virtual_ble import VirtualBle

    air = VirtualBle()
    try:
        frames = encode_frames(np.linspace(0, 2, n), temperature=24.0)
        sensor = air.sensor(frames, rate=rate, address="F0:F1:F2:F3:F4:20")
        t = time.perf_counter()
        s = BleStream(sensor.address, central=air.central(), idle_timeout=1.0)
        connect = time.perf_counter() - t
        sensor.play()
        got = list(s)
        s.close()
        lat = np.array([r.received - sensor.sent[r.seq] for r in got]) * 1e3
        print(
            f"BLE virtual link {rate:6.0f} Hz: {len(got)}/{n} received, {s.dropped} lost, "
            f"connect+discover {connect * 1e3:.0f} ms, latency median {np.median(lat):.3f} ms, "
            f"p99 {np.percentile(lat, 99):.3f} ms, max {lat.max():.3f} ms"
        )
    finally:
        air.close()


if __name__ == "__main__":
    bench_decode()
    if available("bumble"):
        bench_ble(100.0, 500)
        bench_ble(1000.0, 2000)
    else:
        print("BLE: bumble not installed (pip install 'robopercept[ble]')")
