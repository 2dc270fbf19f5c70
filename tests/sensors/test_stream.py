"""Force streams: replay files, serial ports (pyserial's loop:// and a pseudo-terminal)."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np
import pytest

from robopercept.errors import DatasetFormatError, InvalidInputError, SensorError
from robopercept.sensors.fma import FmaTransfer
from robopercept.sensors.stream import (
    ReplayStream,
    SerialStream,
    pack_notification,
    unpack_notification,
)

serial = pytest.importorskip("serial")


def _write_csv(path: Path, lines: list[str]) -> Path:
    path.write_text("stamp,count,status,newtons,push\n" + "\n".join(lines) + "\n")
    return path


def test_replay_counts_round_trip(tmp_path: Path) -> None:
    tf = FmaTransfer()
    rows = [f"{i * 0.01:.2f},{3277 + 10 * i},{2 if i == 3 else 0},,p" for i in range(20)]
    with ReplayStream(_write_csv(tmp_path / "f.csv", rows), transfer=tf) as s:
        got = list(s)
    assert [r.count for r in got] == [3277 + 10 * i for i in range(20)]
    assert got[5].force == pytest.approx(tf.newtons(3327))
    assert s.counters()["stale"] == 1 and s.readings == 20
    # newtons-only recordings (e.g. another sensor) replay as newtons
    p = tmp_path / "n.csv"
    p.write_text("stamp,newtons\n0.0,0.5\n0.1,\n0.2,0.7\n")
    got = list(ReplayStream(p))
    assert got[0].force == 0.5 and np.isnan(got[1].force) and got[1].count is None


@pytest.mark.parametrize(
    ("body", "line", "match"),
    [
        (["0.0,100,0,,p", "0.1,abc,0,,p"], 3, "malformed"),
        (["0.0,100,0,,p", "0.0,101,0,,p"], 3, "does not increase"),
        (["0.0,99999,0,,p"], 2, "out of range"),
        (["0.0,100"], 2, "fields"),
        (["nan,100,0,,p"], 2, "stamp"),
    ],
)
def test_replay_malformed_lines_name_file_and_line(tmp_path: Path, body, line, match) -> None:
    p = _write_csv(tmp_path / "bad.csv", body)
    with pytest.raises(DatasetFormatError, match=match) as e:
        ReplayStream(p)
    assert e.value.line == line and str(p) in str(e.value)


def test_replay_header_and_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "h.csv"
    p.write_text("time,value\n1,2\n")
    with pytest.raises(DatasetFormatError, match="header"):
        ReplayStream(p)
    with pytest.raises(DatasetFormatError, match="cannot open"):
        ReplayStream(tmp_path / "nope.csv")
    with pytest.raises(InvalidInputError, match="speed"):
        ReplayStream.from_arrays([0.0], force=[1.0], speed=0)


def test_notification_payloads() -> None:
    frame = bytes([0x0C, 0xCD, 0x5F, 0x00])
    assert unpack_notification(pack_notification(70000, 2**32 + 5, frame)) == (
        70000 % 65536,
        5,
        frame,
    )
    assert unpack_notification(frame[:2]) == (None, None, frame[:2])
    with pytest.raises(SensorError, match="7 bytes"):
        unpack_notification(b"\x00" * 7)


def test_serial_loopback_lines_gaps_and_garbage() -> None:
    s = SerialStream("loop://", fields=("seq", "stamp_ms", "count"), idle_timeout=0.3)
    lines = [f"{seq},{seq * 10},{3277 + seq}" for seq in (0, 1, 2, 5, 6)]
    s._ser.write(("12,garbage\n" + "\n".join(lines) + "\n").encode())
    got = list(s)
    s.close()
    assert [r.seq for r in got] == [0, 1, 2, 5, 6]
    assert got[3].stamp == pytest.approx(0.05) and got[3].count == 3282
    assert s.malformed == 1 and s.dropped == 2  # seq 3 and 4 never arrived


def test_serial_pty_like_an_arduino() -> None:
    master, slave = os.openpty()
    port = os.ttyname(slave)

    def arduino() -> None:
        for i in range(50):
            os.write(master, f"{i * 10},{3277 + 20 * i}\r\n".encode())

    th = threading.Thread(target=arduino)
    with SerialStream(port, idle_timeout=0.5) as s:
        th.start()
        got = list(s)
    th.join()
    os.close(master)
    os.close(slave)
    assert len(got) == 50 and got[-1].count == 3277 + 980
    assert got[-1].force == pytest.approx(FmaTransfer().newtons(3277 + 980))


def test_serial_errors() -> None:
    with pytest.raises(SensorError, match="cannot open serial port '/dev/robopercept-none'"):
        SerialStream("/dev/robopercept-none")
    with pytest.raises(InvalidInputError, match="fields"):
        SerialStream("loop://", fields=("stamp_ms", "force"))
    s = SerialStream("loop://", idle_timeout=0.3, max_malformed=5)
    s._ser.write(b"x\n" * 6)
    with pytest.raises(SensorError, match="5 malformed lines in a row"):
        list(s)
    s.close()
