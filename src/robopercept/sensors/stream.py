"""Force streams: one interface over a recorded file, a serial port and a BLE sensor.

Every stream is an iterator of :class:`ForceReading` with ``close()`` (also a context manager)
and counters (``readings``, ``stale``, ``faults``, ``dropped`` — readings known to be lost —,
``malformed``, ``reconnects``). Readings carry the sender's stamp when it has one.

BLE notifications (our firmware's payload, :func:`pack_notification`): ``seq`` (uint16 LE),
``stamp_us`` (uint32 LE, the sensor's clock) and the 4-byte FMA frame; a bare 2- or 4-byte FMA
frame is accepted too (then losses cannot be counted). The client reconnects after a dropped
link and counts the notifications it missed from the sequence numbers.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import os
import queue
import struct
import threading
import time
from collections.abc import Callable, Coroutine, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from robopercept.core.errors import DatasetFormatError, InvalidInputError, SensorError
from robopercept.core.extras import require
from robopercept.sensors.fma import (
    STATUS_COMMAND,
    STATUS_FAULT,
    STATUS_STALE,
    FmaTransfer,
    decode_frames,
    encode_frames,
)

__all__ = [
    "FORCE_CHARACTERISTIC_UUID",
    "FORCE_SERVICE_UUID",
    "BleCentral",
    "BleStream",
    "BleakCentral",
    "EventLoopThread",
    "ForceReading",
    "ForceStream",
    "ReplayStream",
    "SerialStream",
    "pack_notification",
    "unpack_notification",
]

#: GATT service / characteristic of our sensor firmware (random 128-bit UUIDs)
FORCE_SERVICE_UUID = "7e1d0000-5f3a-4c1b-9f00-0000f0a00000"
FORCE_CHARACTERISTIC_UUID = "7e1d0001-5f3a-4c1b-9f00-0000f0a00000"
_NOTIFY = struct.Struct("<HI")


def pack_notification(seq: int, stamp_us: int, frame: bytes) -> bytes:
    """One BLE notification: sequence number, sensor stamp (us) and an FMA frame."""
    return _NOTIFY.pack(seq & 0xFFFF, stamp_us & 0xFFFFFFFF) + bytes(frame)


def unpack_notification(payload: bytes) -> tuple[int | None, int | None, bytes]:
    """``(seq, stamp_us, frame)`` of a notification; a bare FMA frame gives ``(None, None, frame)``."""
    n = len(payload)
    if n in (2, 3, 4):
        return None, None, bytes(payload)
    if n in (8, 9, 10):
        seq, us = _NOTIFY.unpack_from(payload)
        return seq, us, bytes(payload[6:])
    raise SensorError(f"BLE notification of {n} bytes: expected 2-4 (FMA frame) or 8-10")


@dataclass(frozen=True)
class ForceReading:
    """One reading.

    Attributes
    ----------
    stamp : float
        s: the source's own time base (recording stamps, the sensor's clock) or, when it has
        none, ``time.time()`` at receipt.
    force : float
        N (NaN for command-mode/fault frames).
    count, status : int or None
        Raw FMA count and status bits (None when the source sends newtons).
    seq : int or None
        Sequence number (BLE).
    received : float
        ``time.perf_counter()`` when the reading arrived.
    """

    stamp: float
    force: float
    count: int | None = None
    status: int | None = None
    seq: int | None = None
    received: float = 0.0


class ForceStream:
    """Base of every force source: iteration, ``close()`` and the counters."""

    def __init__(self, transfer: FmaTransfer | None = None) -> None:
        self.transfer = transfer or FmaTransfer()
        self.readings = 0
        self.stale = 0
        self.faults = 0
        self.dropped = 0
        self.malformed = 0
        self.reconnects = 0
        self.closed = False

    def counters(self) -> dict[str, int]:
        """The stream's counters as a dict."""
        return {
            k: getattr(self, k)
            for k in ("readings", "stale", "faults", "dropped", "malformed", "reconnects")
        }

    def _count_status(self, status: int) -> None:
        self.readings += 1
        self.stale += status == STATUS_STALE
        self.faults += status in (STATUS_COMMAND, STATUS_FAULT)

    def _reading(
        self,
        frame: bytes,
        stamp: float,
        seq: int | None = None,
        received: float | None = None,
    ) -> ForceReading:
        r = decode_frames(frame, transfer=self.transfer, on_fault="count", frame_bytes=len(frame))
        st = int(r.status[0])
        self._count_status(st)
        rec = time.perf_counter() if received is None else received
        return ForceReading(stamp, float(r.force[0]), int(r.count[0]), st, seq, rec)

    def __iter__(self) -> Iterator[ForceReading]:
        raise NotImplementedError

    def close(self) -> None:
        """Release the source (idempotent)."""
        self.closed = True

    def __enter__(self) -> ForceStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ReplayStream(ForceStream):
    """Replay a recording at real speed (``speed=1``), faster (``speed=k``) or at once (None).

    ``ReplayStream(path)`` reads a CSV with a header naming ``stamp`` (s) and ``count`` (with
    optional ``status``; decoded through ``transfer``) or ``newtons`` — the ``force.csv`` that
    ``robopercept force`` writes. A malformed line raises :class:`DatasetFormatError` with the
    file and line. :meth:`from_arrays` replays arrays (e.g. an MIT push recording).
    """

    def __init__(
        self,
        path: str | os.PathLike[str] | None = None,
        *,
        speed: float | None = None,
        transfer: FmaTransfer | None = None,
        _rows: tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]
        | None = None,
    ) -> None:
        super().__init__(transfer)
        if speed is not None and not (np.isfinite(speed) and speed > 0):
            raise InvalidInputError(f"speed must be > 0 (or None for no pacing), got {speed!r}")
        self.speed = speed
        self.path = None if path is None else Path(path)
        if _rows is None:
            if self.path is None:
                raise InvalidInputError("give a recording path (or use ReplayStream.from_arrays)")
            _rows = _read_force_csv(self.path)
        self._stamps, self._count, self._status, self._newtons = _rows

    @classmethod
    def from_arrays(
        cls,
        stamps: Sequence[float] | np.ndarray,
        *,
        force: np.ndarray | None = None,
        count: np.ndarray | None = None,
        status: np.ndarray | None = None,
        speed: float | None = None,
        transfer: FmaTransfer | None = None,
    ) -> ReplayStream:
        """Replay arrays: stamps (s) with ``force`` (N) or ``count`` (+ ``status``)."""
        t = np.asarray(stamps, dtype=float)
        if (force is None) == (count is None):
            raise InvalidInputError("give exactly one of force or count")
        vals = np.asarray(force if force is not None else count)
        if t.ndim != 1 or vals.shape != t.shape:
            raise InvalidInputError(f"stamps {t.shape} and values {vals.shape} must be (N,) alike")
        c = None if count is None else np.asarray(count, dtype=np.int64)
        s = None if status is None else np.asarray(status, dtype=np.int64)
        f = None if force is None else np.asarray(force, dtype=float)
        return cls(speed=speed, transfer=transfer, _rows=(t, c, s, f))

    def stamp_rate(self) -> float | None:
        """Hz from the recording's median stamp step, within [1, 10000] (None: no step > 0)."""
        d = np.diff(self._stamps)
        d = d[np.isfinite(d) & (d > 0)]
        return float(np.clip(1.0 / np.median(d), 1.0, 10_000.0)) if d.size else None

    def __iter__(self) -> Iterator[ForceReading]:
        t = self._stamps
        dec = None
        if self._count is not None:  # decoded once, vectorised (not frame by frame)
            st = 0 if self._status is None else self._status
            dec = decode_frames(
                encode_frames(count=self._count, status=st),
                transfer=self.transfer,
                on_fault="count",
            )
        start_wall = time.perf_counter()
        for i in range(t.size):
            if self.closed:
                return
            if self.speed is not None:
                due = start_wall + (t[i] - t[0]) / self.speed
                delay = due - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            if dec is not None:
                st_i = int(dec.status[i])
                self._count_status(st_i)
                yield ForceReading(
                    float(t[i]),
                    float(dec.force[i]),
                    int(dec.count[i]),
                    st_i,
                    None,
                    time.perf_counter(),
                )
            else:
                self.readings += 1
                yield ForceReading(
                    float(t[i]), float(self._newtons[i]), received=time.perf_counter()
                )  # type: ignore[index]


def _read_force_csv(
    path: Path,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    try:
        fh = path.open(newline="", encoding="utf-8")
    except OSError as e:
        raise DatasetFormatError(f"cannot open recording ({e.strerror})", path) from None
    with fh:
        try:
            rows = list(csv.reader(fh))
        except (csv.Error, UnicodeDecodeError) as e:
            raise DatasetFormatError(f"not a CSV text file ({e})", path) from None
    if not rows:
        raise DatasetFormatError("empty recording", path)
    head = [h.strip().lower() for h in rows[0]]
    if "stamp" not in head or not ({"count", "newtons"} & set(head)):
        raise DatasetFormatError(
            f"header must name 'stamp' and 'count' or 'newtons', got {rows[0]}", path, 1
        )
    ci = {h: head.index(h) for h in ("stamp", "count", "status", "newtons") if h in head}
    use_count = "count" in ci
    t, c, s, f = [], [], [], []
    for n, row in enumerate(rows[1:], 2):
        if not row or not "".join(row).strip():
            continue
        try:
            if len(row) < len(head):
                raise ValueError(f"{len(row)} fields, header has {len(head)}")
            stamp = float(row[ci["stamp"]])
            if not np.isfinite(stamp):
                raise ValueError(f"stamp {row[ci['stamp']]!r}")
            if use_count:
                cnt = int(row[ci["count"]])
                sts = int(row[ci["status"]]) if "status" in ci else 0
                if not (0 <= cnt < 1 << 14 and 0 <= sts <= 3):
                    raise ValueError(f"count {cnt} / status {sts} out of range")
                c.append(cnt)
                s.append(sts)
            else:
                val = float(row[ci["newtons"]]) if row[ci["newtons"]].strip() else float("nan")
                f.append(val)
        except ValueError as e:
            raise DatasetFormatError(
                f"malformed reading ({e}): {','.join(row)!r}", path, n
            ) from None
        if t and stamp <= t[-1]:
            raise DatasetFormatError(
                f"stamp {stamp!r} does not increase (previous {t[-1]!r})", path, n
            )
        t.append(stamp)
    if not t:
        raise DatasetFormatError("recording has a header but no readings", path)
    ta = np.asarray(t)
    if use_count:
        return ta, np.asarray(c, np.int64), np.asarray(s, np.int64), None
    return ta, None, None, np.asarray(f)


#: fields a serial line may hold, in the order given by ``fields``
_SERIAL_FIELDS = ("stamp_ms", "stamp_s", "seq", "count", "status", "newtons", "frame_hex")


class SerialStream(ForceStream):
    """Readings from a serial port (pyserial).

    ``port`` may be any pyserial URL, e.g. ``/dev/ttyACM0``, ``COM3``, ``socket://host:port``
    or ``loop://``.

    The Arduino sends one reading per line; ``fields`` names its comma/space separated fields
    (default ``("stamp_ms", "count")``; also ``stamp_s``, ``seq``, ``status``, ``newtons``,
    ``frame_hex`` — the raw 2-4 frame bytes in hex). A line that does not parse (e.g. a partial
    first line) is counted in ``malformed`` and skipped; ``max_malformed`` in a row raise.
    Iteration ends after ``idle_timeout`` s without a line (``None``: never) or on ``close()``.
    """

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = 115200,
        fields: Sequence[str] = ("stamp_ms", "count"),
        idle_timeout: float | None = 2.0,
        max_malformed: int = 20,
        transfer: FmaTransfer | None = None,
    ) -> None:
        super().__init__(transfer)
        bad = [f for f in fields if f not in _SERIAL_FIELDS]
        if bad or not ({"count", "newtons", "frame_hex"} & set(fields)):
            raise InvalidInputError(
                f"fields must come from {_SERIAL_FIELDS} and include count, newtons or "
                f"frame_hex; got {tuple(fields)}"
            )
        serial = require("serial", "ble", "reading a force sensor over a serial port")
        self.fields = tuple(fields)
        self.idle_timeout = idle_timeout
        self.max_malformed = max_malformed
        self.port = port
        try:
            self._ser = serial.serial_for_url(port, baudrate=baudrate, timeout=0.1)
        except (serial.SerialException, OSError, ValueError) as e:
            raise SensorError(f"cannot open serial port {port!r}: {e}") from None
        self._buf = b""

    def parse_line(self, line: str) -> ForceReading:
        """One line -> a reading (raises ``ValueError`` when it does not parse)."""
        parts = line.replace(",", " ").split()
        if len(parts) != len(self.fields):
            raise ValueError(f"{len(parts)} fields, expected {len(self.fields)}")
        v = dict(zip(self.fields, parts, strict=True))
        stamp = (
            float(v["stamp_ms"]) / 1000.0
            if "stamp_ms" in v
            else float(v["stamp_s"])
            if "stamp_s" in v
            else time.time()
        )
        seq = int(v["seq"]) if "seq" in v else None
        if "frame_hex" in v:
            frame = bytes.fromhex(v["frame_hex"])
        elif "count" in v:
            cnt, st = int(v["count"]), int(v.get("status", 0))
            if not (0 <= cnt < 1 << 14 and 0 <= st <= 3):
                raise ValueError(f"count {cnt} / status {st} out of range")
            frame = bytes([(st << 6) | (cnt >> 8), cnt & 0xFF])
        else:
            f = float(v["newtons"])
            self.readings += 1
            return ForceReading(stamp, f, seq=seq, received=time.perf_counter())
        if len(frame) not in (2, 3, 4):
            raise ValueError(f"frame of {len(frame)} bytes")
        return self._reading(frame, stamp, seq)

    def __iter__(self) -> Iterator[ForceReading]:
        last = time.perf_counter()
        bad_run = 0
        last_seq: int | None = None
        while not self.closed:
            chunk = self._ser.read(self._ser.in_waiting or 1)
            if chunk:
                last = time.perf_counter()
                self._buf += chunk
            elif self.idle_timeout is not None and time.perf_counter() - last > self.idle_timeout:
                return
            while b"\n" in self._buf:
                raw, self._buf = self._buf.split(b"\n", 1)
                line = raw.decode("ascii", "replace").strip()
                if not line:
                    continue
                try:
                    r = self.parse_line(line)
                except ValueError as e:
                    self.malformed += 1
                    bad_run += 1
                    if bad_run >= self.max_malformed:
                        raise SensorError(
                            f"{bad_run} malformed lines in a row from {self.port!r} (last: "
                            f"{line[:60]!r}: {e}); check the baud rate and the fields "
                            f"{self.fields}"
                        ) from None
                    continue
                bad_run = 0
                if r.seq is not None and last_seq is not None:
                    self.dropped += (r.seq - last_seq - 1) % 65536
                last_seq = r.seq if r.seq is not None else last_seq
                yield r

    def close(self) -> None:
        """Close the port."""
        if not self.closed:
            self.closed = True
            with contextlib.suppress(Exception):
                self._ser.close()


class EventLoopThread:
    """An asyncio event loop running in a daemon thread (BLE stacks are asyncio)."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()

    def run(self, coro: Coroutine[Any, Any, Any], timeout: float | None = None) -> Any:
        """Run ``coro`` on the loop and wait for its result (``TimeoutError`` after ``timeout``)."""
        fut = asyncio.run_coroutine_threadsafe(coro, self.loop)
        try:
            return fut.result(timeout)
        except TimeoutError:
            fut.cancel()
            raise

    def stop(self) -> None:
        """Stop the loop and join the thread."""
        if self.loop.is_running():
            self.loop.call_soon_threadsafe(self.loop.stop)
            self._thread.join(timeout=5)


class BleCentral(Protocol):
    """What :class:`BleStream` needs from a BLE stack (bleak for radios, bumble for tests)."""

    loop_thread: EventLoopThread

    async def connect(self, address: str, timeout: float) -> None:
        """Connect to ``address`` (raise on failure)."""
        ...

    async def subscribe(self, char_uuid: str, callback: Callable[[bytes], None]) -> None:
        """Enable notifications of ``char_uuid``."""
        ...

    async def disconnect(self) -> None:
        """Drop the connection (no error if none)."""
        ...

    def on_disconnect(self, callback: Callable[[], None]) -> None:
        """Register a callback for a link lost without :meth:`disconnect`."""
        ...


class BleakCentral:
    """:class:`BleCentral` over bleak (BlueZ, CoreBluetooth, WinRT): real radios."""

    def __init__(self) -> None:
        self._bleak = require("bleak", "ble", "reading a BLE force sensor")
        self.loop_thread = EventLoopThread()
        self._client: Any = None
        self._on_disc: Callable[[], None] | None = None
        self._closing = False

    async def connect(self, address: str, timeout: float) -> None:
        """Connect with bleak's ``BleakClient``."""
        self._closing = False

        def lost(_client: Any) -> None:
            if not self._closing and self._on_disc is not None:
                self._on_disc()

        self._client = self._bleak.BleakClient(address, disconnected_callback=lost, timeout=timeout)
        await self._client.connect()

    async def subscribe(self, char_uuid: str, callback: Callable[[bytes], None]) -> None:
        """``start_notify`` on the characteristic."""
        await self._client.start_notify(char_uuid, lambda _c, data: callback(bytes(data)))

    async def disconnect(self) -> None:
        """Disconnect."""
        self._closing = True
        if self._client is not None:
            with contextlib.suppress(Exception):
                await self._client.disconnect()

    def on_disconnect(self, callback: Callable[[], None]) -> None:
        """Register the lost-link callback."""
        self._on_disc = callback


_END = object()


class BleStream(ForceStream):
    """Readings from a BLE force sensor's notifications.

    Parameters
    ----------
    address : str
        The sensor's BLE address (or, with bleak on macOS, its UUID).
    central : BleCentral, optional
        The BLE stack; default :class:`BleakCentral` (needs the ``[ble]`` extra). Tests pass
        :meth:`robopercept.sensors.virtual_ble.VirtualBle.central`.
    connect_timeout : float
        s to connect and subscribe; a device that does not answer raises :class:`SensorError`.
    reconnect : int
        Attempts to re-establish a dropped link (0 = none); each lost link counts in
        ``reconnects`` and the notifications missed meanwhile in ``dropped``.
    idle_timeout : float or None
        Iteration ends after this many s without a notification (None: only ``close()`` ends it).
    """

    def __init__(
        self,
        address: str,
        *,
        central: BleCentral | None = None,
        char_uuid: str = FORCE_CHARACTERISTIC_UUID,
        connect_timeout: float = 10.0,
        reconnect: int = 3,
        idle_timeout: float | None = 2.0,
        transfer: FmaTransfer | None = None,
    ) -> None:
        super().__init__(transfer)
        self.address = address
        self.central = central if central is not None else BleakCentral()
        self.char_uuid = char_uuid
        self.connect_timeout = connect_timeout
        self.max_reconnects = reconnect
        self.idle_timeout = idle_timeout
        self.disconnects = 0
        self._q: queue.Queue[Any] = queue.Queue()
        self._last_seq: int | None = None
        self._last_us: int | None = None
        self._wraps = 0
        self._reconnecting: asyncio.Future[None] | None = None
        self.central.on_disconnect(self._lost)
        self._connect()

    def _connect(self) -> None:
        async def go() -> None:
            await asyncio.wait_for(
                self.central.connect(self.address, self.connect_timeout), self.connect_timeout
            )
            await self.central.subscribe(self.char_uuid, self._notified)

        try:
            self.central.loop_thread.run(go(), self.connect_timeout + 1.0)
        except TimeoutError:
            raise SensorError(
                f"BLE device {self.address!r} did not answer within {self.connect_timeout} s "
                "(is it powered, advertising and in range?)"
            ) from None
        except SensorError:
            raise
        except (FileNotFoundError, ConnectionRefusedError) as e:
            raise SensorError(
                f"cannot connect to BLE device {self.address!r}: no Bluetooth stack is reachable "
                f"({e}); on Linux bleak talks to BlueZ over D-Bus: is bluetoothd running and is "
                "there an adapter?"
            ) from None
        except Exception as e:
            raise SensorError(f"cannot connect to BLE device {self.address!r}: {e}") from None

    def _notified(self, payload: bytes) -> None:  # runs on the BLE loop thread
        self._q.put((time.perf_counter(), bytes(payload)))

    def _lost(self) -> None:  # runs on the BLE loop thread
        if self.closed:
            return
        self.disconnects += 1
        self._reconnecting = asyncio.ensure_future(
            self._reconnect(), loop=self.central.loop_thread.loop
        )

    async def _reconnect(self) -> None:
        for attempt in range(self.max_reconnects):
            try:
                await asyncio.wait_for(
                    self.central.connect(self.address, self.connect_timeout), self.connect_timeout
                )
                await self.central.subscribe(self.char_uuid, self._notified)
                self.reconnects += 1
                return
            except Exception:
                await asyncio.sleep(0.2 * 2**attempt)
        self._q.put(
            SensorError(
                f"lost the link to BLE device {self.address!r} and could not reconnect in "
                f"{self.max_reconnects} attempts"
            )
        )

    def __iter__(self) -> Iterator[ForceReading]:
        while not self.closed:
            try:
                item = self._q.get(timeout=self.idle_timeout)
            except queue.Empty:
                return
            if item is _END:
                return
            if isinstance(item, SensorError):
                raise item
            received, payload = item
            try:
                seq, us, frame = unpack_notification(payload)
            except SensorError:
                self.malformed += 1
                continue
            if seq is not None:
                if self._last_seq is not None:
                    self.dropped += (seq - self._last_seq - 1) % 65536
                self._last_seq = seq
            if us is not None:
                # the sensor's uint32 microsecond clock wraps every 71.6 min: unwrap it
                if self._last_us is not None and us < self._last_us - (1 << 31):
                    self._wraps += 1
                self._last_us = us
                stamp = (us + (self._wraps << 32)) / 1e6
            else:
                stamp = time.time()
            yield self._reading(frame, stamp, seq, received)

    def close(self) -> None:
        """Disconnect and stop the iteration."""
        if self.closed:
            return
        self.closed = True
        self._q.put(_END)
        with contextlib.suppress(Exception):
            self.central.loop_thread.run(self.central.disconnect(), 5.0)
