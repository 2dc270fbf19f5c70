"""A virtual BLE force sensor on bumble's in-process link: the whole BLE path without hardware.

:class:`VirtualBle` owns an event loop thread and a bumble ``LocalLink``;
:meth:`VirtualBle.sensor` adds a peripheral (GATT server with the force characteristic) that
plays FMA frames as notifications at a fixed rate, :meth:`VirtualBle.central` a client for
:class:`~robopercept.sensors.stream.BleStream`. Advertising, connect, service discovery,
subscribe, notify, disconnect and reconnect all run through bumble's controller and host
stacks (``pip install 'robopercept[ble]'``).
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from robopercept.core.errors import InvalidInputError, SensorError
from robopercept.core.extras import require
from robopercept.sensors.stream import (
    FORCE_CHARACTERISTIC_UUID,
    FORCE_SERVICE_UUID,
    EventLoopThread,
    pack_notification,
)

__all__ = ["BumbleCentral", "VirtualBle", "VirtualForceSensor"]


def _bumble() -> dict[str, Any]:
    require("bumble", "ble", "the virtual BLE force sensor")
    from bumble.controller import Controller
    from bumble.core import UUID
    from bumble.device import Device, Peer
    from bumble.gatt import Characteristic, Service
    from bumble.hci import Address
    from bumble.host import Host
    from bumble.link import LocalLink
    from bumble.transport.common import AsyncPipeSink

    return {
        "Controller": Controller,
        "UUID": UUID,
        "Device": Device,
        "Peer": Peer,
        "Characteristic": Characteristic,
        "Service": Service,
        "Address": Address,
        "Host": Host,
        "LocalLink": LocalLink,
        "AsyncPipeSink": AsyncPipeSink,
    }


class VirtualBle:
    """One in-process BLE "air": a loop thread and a bumble ``LocalLink``."""

    def __init__(self) -> None:
        self.b = _bumble()
        self.loop_thread = EventLoopThread()
        self.link = self.loop_thread.run(self._make_link(), 5.0)
        self._n = 0

    async def _make_link(self) -> Any:
        return self.b["LocalLink"]()

    def _device(self, name: str, address: str) -> Any:
        b = self.b
        ctrl = b["Controller"](name, link=self.link, public_address=address)
        host = b["Host"](ctrl, b["AsyncPipeSink"](ctrl))
        return b["Device"](name=name, address=b["Address"](address), host=host)

    def sensor(
        self,
        frames: np.ndarray,
        *,
        rate: float = 100.0,
        address: str = "F0:F1:F2:F3:F4:01",
    ) -> VirtualForceSensor:
        """A peripheral at ``address`` that will play ``frames`` ((N, 2..4) uint8) at ``rate`` Hz."""
        return VirtualForceSensor(self, frames, rate=rate, address=address)

    def central(self, address: str | None = None) -> BumbleCentral:
        """A client device on this link."""
        self._n += 1
        return BumbleCentral(self, address or f"F0:F1:F2:F3:F5:{self._n:02X}")

    def close(self) -> None:
        """Stop the loop."""
        self.loop_thread.stop()


class VirtualForceSensor:
    """The sensor firmware, simulated: a GATT server that notifies one frame per tick.

    ``play()`` starts the playback (sequence numbers 0, 1, ...; stamps ``i / rate`` s);
    notifications due while no central is subscribed are lost, exactly like a real sensor's.
    ``sent`` holds the ``time.perf_counter()`` of each notification (NaN if nobody was
    connected), for latency measurement. ``drop_link()`` drops the connection from the
    sensor's side (as a radio dropout would); the sensor keeps advertising.
    """

    def __init__(self, air: VirtualBle, frames: np.ndarray, *, rate: float, address: str) -> None:
        f = np.asarray(frames, dtype=np.uint8)
        if f.ndim != 2 or f.shape[1] not in (2, 3, 4) or f.shape[0] == 0:
            raise InvalidInputError(f"frames must be (N >= 1, 2..4) bytes, got {f.shape}")
        if not (np.isfinite(rate) and 0 < rate <= 10_000):
            raise InvalidInputError(f"rate must be in (0, 10000] Hz, got {rate!r}")
        self.air, self.frames, self.rate, self.address = air, f, float(rate), address
        self.sent = np.full(f.shape[0], np.nan)
        self._task: asyncio.Future[Any] | None = None
        self.device = air.loop_thread.run(self._start(), 10.0)

    async def _start(self) -> Any:
        b = self.air.b
        dev = self.air._device("robopercept-fma", self.address)
        props = b["Characteristic"].Properties
        self.characteristic = b["Characteristic"](
            FORCE_CHARACTERISTIC_UUID,
            props.READ | props.NOTIFY,
            b["Characteristic"].READABLE,
            bytes(10),
        )
        dev.add_service(b["Service"](FORCE_SERVICE_UUID, [self.characteristic]))
        await dev.power_on()
        await dev.start_advertising(auto_restart=True)
        return dev

    async def _play(self) -> None:
        dev, ch = self.device, self.characteristic
        t0 = time.perf_counter()
        for i in range(self.frames.shape[0]):
            due = t0 + i / self.rate
            delay = due - time.perf_counter()
            if delay > 0:
                await asyncio.sleep(delay)
            payload = pack_notification(i, round(i / self.rate * 1e6), self.frames[i].tobytes())
            if dev.connections:
                with contextlib.suppress(Exception):
                    await dev.notify_subscribers(ch, payload)
                    self.sent[i] = time.perf_counter()

    def play(self) -> None:
        """Start the playback (returns at once)."""
        loop = self.air.loop_thread.loop
        self._task = asyncio.run_coroutine_threadsafe(self._play(), loop)  # type: ignore[assignment]

    def wait(self, timeout: float | None = None) -> None:
        """Block until the playback has sent its last frame."""
        if self._task is not None:
            self._task.result(timeout)  # type: ignore[union-attr]

    def drop_link(self) -> None:
        """Disconnect every central from the sensor's side."""

        async def drop() -> None:
            for conn in list(self.device.connections.values()):
                with contextlib.suppress(Exception):
                    await conn.disconnect()

        self.air.loop_thread.run(drop(), 5.0)


class BumbleCentral:
    """:class:`~robopercept.sensors.stream.BleCentral` on a :class:`VirtualBle` link."""

    def __init__(self, air: VirtualBle, address: str) -> None:
        self.air = air
        self.loop_thread = air.loop_thread
        self._on_disc: Callable[[], None] | None = None
        self._conn: Any = None
        self._closing = False
        self.device = air.loop_thread.run(self._start(address), 10.0)

    async def _start(self, address: str) -> Any:
        dev = self.air._device("robopercept-arm", address)
        await dev.power_on()
        return dev

    async def connect(self, address: str, timeout: float) -> None:
        """Connect (scanning is implicit on the local link)."""
        self._closing = False
        try:
            conn = await self.device.connect(address, timeout=timeout)
        except Exception as e:
            raise SensorError(f"BLE connect to {address!r} failed: {e}") from None
        self._conn = conn

        def lost(*_a: Any) -> None:
            if not self._closing and self._on_disc is not None:
                self._on_disc()

        conn.on("disconnection", lost)
        self._peer = self.air.b["Peer"](conn)
        await self._peer.discover_services()
        await self._peer.discover_characteristics()

    async def subscribe(self, char_uuid: str, callback: Callable[[bytes], None]) -> None:
        """Subscribe to the characteristic's notifications."""
        chars = self._peer.get_characteristics_by_uuid(self.air.b["UUID"](char_uuid))
        if not chars:
            raise SensorError(f"the BLE device has no characteristic {char_uuid}")
        await chars[0].subscribe(lambda v: callback(bytes(v)))

    async def disconnect(self) -> None:
        """Disconnect."""
        self._closing = True
        if self._conn is not None:
            with contextlib.suppress(Exception):
                await self._conn.disconnect()

    def on_disconnect(self, callback: Callable[[], None]) -> None:
        """Register the lost-link callback."""
        self._on_disc = callback
