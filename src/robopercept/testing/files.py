"""Hostile files for tests of the readers (the bad-input probe's inputs)."""

from __future__ import annotations

import struct
import zlib

__all__ = ["png_bomb"]


def png_bomb(width: int = 100000, height: int = 100000) -> bytes:
    """A 69-byte PNG whose header claims ``width x height`` pixels (reliability D8)."""

    def chunk(t: bytes, d: bytes) -> bytes:
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(bytes(100)))
        + chunk(b"IEND", b"")
    )
