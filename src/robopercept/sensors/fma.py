"""Honeywell MicroForce FMA frames -> newtons: status bits, 14-bit counts, temperature, tare.

A frame is what one SPI (or I2C) read returns: byte 0 bits 7-6 are the status (00 normal,
01 command mode, 10 stale: the sensor has not updated since the last read, 11 diagnostic
fault), the 14-bit count is ``((b0 & 0x3F) << 8) | b1``; an optional third byte is an 8-bit
temperature and a third plus fourth byte an 11-bit temperature. The transfer function is
``F = force_range * (count - offset) / (count_max - count_min)``, with ``offset = count_min``
until :meth:`FmaTransfer.tared` estimates the real zero from no-contact readings.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from robopercept.core.errors import InvalidInputError, SensorError, ShapeError

__all__ = [
    "COUNT_MAX",
    "STATUS_COMMAND",
    "STATUS_FAULT",
    "STATUS_NORMAL",
    "STATUS_STALE",
    "FmaReadings",
    "FmaTransfer",
    "decode_frames",
    "encode_frames",
]

#: largest 14-bit count
COUNT_MAX = (1 << 14) - 1
STATUS_NORMAL, STATUS_COMMAND, STATUS_STALE, STATUS_FAULT = 0, 1, 2, 3
_STATUS_NAMES = {0: "normal", 1: "command mode", 2: "stale", 3: "diagnostic fault"}

#: transfer-function options of the part number: (count_min, count_max) as fractions of 2^14
_OPTIONS = {"A": (0.10, 0.90), "C": (0.20, 0.80)}
_PART = re.compile(r"^FMA[A-Z]{3}[A-Z0-9]{2}(\d{3})[A-Z]{2}[0-9S]([A-Z])(\d)$")


@dataclass(frozen=True)
class FmaTransfer:
    """Counts <-> newtons of one FMA sensor.

    Parameters
    ----------
    force_range : float
        Rated full-scale force in N (5, 15 or 25 for the catalogue parts).
    count_min, count_max : int
        Counts at 0 N and at ``force_range`` per the datasheet option (A: 10-90 %,
        C: 20-80 % of 2^14).
    offset : int or float, optional
        The zero-force count actually used; defaults to ``count_min``. :meth:`tared` sets it.
    """

    force_range: float = 5.0
    count_min: int = 3277
    count_max: int = 13107
    offset: float | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.force_range) and self.force_range > 0):
            raise InvalidInputError(f"force_range must be > 0 N, got {self.force_range!r}")
        if not (0 <= self.count_min < self.count_max <= COUNT_MAX):
            raise InvalidInputError(
                f"need 0 <= count_min < count_max <= {COUNT_MAX}, got "
                f"count_min={self.count_min!r}, count_max={self.count_max!r}"
            )
        if self.offset is not None and not (0 <= self.offset <= COUNT_MAX):
            raise InvalidInputError(
                f"offset must be a count in [0, {COUNT_MAX}], got {self.offset!r}"
            )

    @classmethod
    def option(cls, letter: str, force_range: float = 5.0) -> FmaTransfer:
        """The datasheet calibration ``A`` (10-90 %) or ``C`` (20-80 %)."""
        if letter not in _OPTIONS:
            raise InvalidInputError(
                f"transfer option must be one of {sorted(_OPTIONS)}, got {letter!r}"
            )
        lo, hi = _OPTIONS[letter]
        return cls(force_range, round(lo * (1 << 14)), round(hi * (1 << 14)))

    @classmethod
    def from_part_number(cls, part: str) -> FmaTransfer:
        """Transfer function of a catalogue part, e.g. ``FMAMSDXX005WC2C3`` (5 N, option C)."""
        m = _PART.match(part.strip().upper())
        if m is None:
            raise InvalidInputError(
                f"not an FMA part number: {part!r} (expected e.g. 'FMAMSDXX005WC2C3')"
            )
        return cls.option(m.group(2), force_range=float(int(m.group(1))))

    @property
    def zero(self) -> float:
        """Count at 0 N."""
        return float(self.count_min if self.offset is None else self.offset)

    @property
    def newtons_per_count(self) -> float:
        """Sensitivity in N per count."""
        return self.force_range / (self.count_max - self.count_min)

    def newtons(self, count: np.ndarray | float) -> np.ndarray:
        """Force in N for counts (any shape)."""
        return (np.asarray(count, dtype=float) - self.zero) * self.newtons_per_count

    def counts(self, force: np.ndarray | float) -> np.ndarray:
        """Nearest 14-bit counts for forces in N (saturating at 0 and 2^14 - 1)."""
        c = np.rint(np.asarray(force, dtype=float) / self.newtons_per_count + self.zero)
        return np.clip(c, 0, COUNT_MAX).astype(np.int64)

    def tared(self, counts: np.ndarray, max_spread: float = 0.05) -> FmaTransfer:
        """Return this transfer with the zero offset estimated from no-contact counts.

        Parameters
        ----------
        counts : (N,) array
            Counts read with nothing touching the sensor (N >= 5).
        max_spread : float
            Largest robust spread (1.4826 x MAD) of those counts, in N; a larger one means
            something touched the sensor while taring and raises :class:`SensorError`.
        """
        c = np.asarray(counts, dtype=float).ravel()
        if c.size < 5 or not np.all(np.isfinite(c)):
            raise InvalidInputError(f"tare needs >= 5 finite counts, got {c.size}")
        med = float(np.median(c))
        spread = 1.4826 * float(np.median(np.abs(c - med))) * self.newtons_per_count
        if spread > max_spread:
            raise SensorError(
                f"tare readings spread {spread:.3f} N (> {max_spread} N): the sensor was "
                "touched while taring; tare with nothing in contact"
            )
        return replace(self, offset=med)


@dataclass(frozen=True)
class FmaReadings:
    """Decoded frames, one row per frame.

    Attributes
    ----------
    count : (N,) int64
        14-bit counts.
    status : (N,) uint8
        0 normal, 1 command mode, 2 stale, 3 diagnostic fault.
    force : (N,) float64
        N; NaN for command-mode and fault frames.
    temperature : (N,) float64 or None
        deg C from the optional temperature bytes (None for 2-byte frames).
    """

    count: np.ndarray
    status: np.ndarray
    force: np.ndarray
    temperature: np.ndarray | None

    @property
    def stale(self) -> np.ndarray:
        """(N,) bool: the sensor had not updated since the previous read."""
        return self.status == STATUS_STALE

    @property
    def invalid(self) -> np.ndarray:
        """(N,) bool: command-mode or diagnostic-fault frames (no force)."""
        return (self.status == STATUS_COMMAND) | (self.status == STATUS_FAULT)

    @property
    def n_faults(self) -> int:
        """Number of command-mode or fault frames."""
        return int(self.invalid.sum())

    def __len__(self) -> int:
        return int(self.count.shape[0])


def _as_frames(frames: object, frame_bytes: int | None) -> np.ndarray:
    if isinstance(frames, (bytes, bytearray, memoryview)):
        buf = np.frombuffer(bytes(frames), dtype=np.uint8)
        n = frame_bytes or 2
        if n not in (2, 3, 4):
            raise InvalidInputError(f"frame_bytes must be 2, 3 or 4, got {n!r}")
        if buf.size == 0 or buf.size % n:
            raise SensorError(
                f"truncated FMA data: {buf.size} byte(s) is not a whole number of {n}-byte frames"
            )
        return buf.reshape(-1, n)
    a = np.asarray(frames)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] not in (2, 3, 4):
        if a.ndim == 2 and a.shape[1] < 2:
            raise SensorError(f"truncated FMA frame: {a.shape[1]} byte(s), need 2 to 4")
        raise ShapeError(f"frames must be (N, 2|3|4) bytes, got shape {a.shape}")
    if a.dtype != np.uint8:
        if not np.issubdtype(a.dtype, np.integer) or (a.size and (a.min() < 0 or a.max() > 255)):
            raise InvalidInputError(f"frames must be bytes (uint8 0-255), got dtype {a.dtype}")
        a = a.astype(np.uint8)
    return a


def decode_frames(
    frames: object,
    *,
    transfer: FmaTransfer | None = None,
    on_fault: Literal["raise", "count"] = "raise",
    frame_bytes: int | None = None,
) -> FmaReadings:
    """Decode FMA frames (vectorised).

    Parameters
    ----------
    frames : bytes or (N, 2|3|4) uint8 array
        Raw frames; a bytes buffer is split into ``frame_bytes``-byte frames (default 2).
        A single frame may be given as ``(2,)``..``(4,)``.
    transfer : FmaTransfer, optional
        Counts -> newtons (default: 5 N, option C, datasheet zero).
    on_fault : {"raise", "count"}
        Command-mode or diagnostic-fault frames raise :class:`SensorError` (naming the first
        one) or get force NaN and are counted in :attr:`FmaReadings.n_faults`.
    frame_bytes : int, optional
        Frame length for a bytes buffer.

    Returns
    -------
    FmaReadings
        Stale frames keep their (repeated) count and force and are flagged in ``.stale``.
    """
    if on_fault not in ("raise", "count"):
        raise InvalidInputError(f"on_fault must be 'raise' or 'count', got {on_fault!r}")
    a = _as_frames(frames, frame_bytes)
    tf = transfer or FmaTransfer()
    b0 = a[:, 0].astype(np.int64)
    status = (b0 >> 6).astype(np.uint8)
    count = ((b0 & 0x3F) << 8) | a[:, 1].astype(np.int64)
    bad = (status == STATUS_COMMAND) | (status == STATUS_FAULT)
    if on_fault == "raise" and bad.any():
        i = int(np.argmax(bad))
        raise SensorError(
            f"FMA frame {i} reports {_STATUS_NAMES[int(status[i])]} (status bits "
            f"{int(status[i]):02b}, bytes {a[i].tobytes().hex()}); pass on_fault='count' to "
            "keep decoding"
        )
    force = tf.newtons(count)
    force[bad] = np.nan
    temp = None
    if a.shape[1] == 3:
        temp = a[:, 2].astype(float) * (200.0 / 255.0) - 50.0
    elif a.shape[1] == 4:
        t11 = (a[:, 2].astype(np.int64) << 3) | (a[:, 3].astype(np.int64) >> 5)
        temp = t11.astype(float) * (200.0 / 2047.0) - 50.0
    return FmaReadings(count, status, force, temp)


def encode_frames(
    force: np.ndarray | None = None,
    *,
    count: np.ndarray | None = None,
    status: np.ndarray | int = STATUS_NORMAL,
    temperature: np.ndarray | float | None = None,
    transfer: FmaTransfer | None = None,
) -> np.ndarray:
    """Build FMA frames (the inverse of :func:`decode_frames`), e.g. for a virtual sensor.

    Parameters
    ----------
    force : (N,) array, optional
        N (converted with ``transfer``, saturating); or give ``count`` directly.
    count : (N,) int array, optional
        14-bit counts.
    status : int or (N,) array
        Status bits per frame.
    temperature : float or (N,) array, optional
        deg C; adds the two 11-bit temperature bytes.

    Returns
    -------
    (N, 2) or (N, 4) uint8
    """
    tf = transfer or FmaTransfer()
    if (force is None) == (count is None):
        raise InvalidInputError("give exactly one of force or count")
    c = tf.counts(force) if force is not None else np.asarray(count, dtype=np.int64)
    c = np.atleast_1d(c)
    if c.size and (c.min() < 0 or c.max() > COUNT_MAX):
        raise InvalidInputError(f"counts must be in [0, {COUNT_MAX}]")
    st = np.broadcast_to(np.asarray(status, dtype=np.int64), c.shape)
    if st.size and (st.min() < 0 or st.max() > 3):
        raise InvalidInputError("status must be 0..3")
    b = [(st << 6) | (c >> 8), c & 0xFF]
    if temperature is not None:
        t = np.broadcast_to(np.asarray(temperature, dtype=float), c.shape)
        t11 = np.clip(np.rint((t + 50.0) * (2047.0 / 200.0)), 0, 2047).astype(np.int64)
        b += [t11 >> 3, (t11 & 0x7) << 5]
    return np.stack(b, axis=1).astype(np.uint8)
