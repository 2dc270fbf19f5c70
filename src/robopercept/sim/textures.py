"""Procedural surface textures: brightness multipliers evaluated at surface coordinates in m.

Deterministic (integer hashing, no RNG state) and vectorised, so walls, floors and meshes can be
shaded per pixel without texture images.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TEXTURE_CODES", "checker", "shade", "texture"]

#: Texture names and the integer codes the GLSL shading uses for them.
TEXTURE_CODES = {
    "plain": 0,
    "plaster": 1,
    "concrete": 2,
    "carpet": 3,
    "wood": 4,
    "tiles": 5,
    "brick": 6,
    "poster": 7,
}


def _hash(ix: np.ndarray, iy: np.ndarray, salt: int = 0) -> np.ndarray:
    """Uniform [0, 1) per integer lattice point.

    32-bit unsigned arithmetic (wrapping), so the GLSL shaders of
    :mod:`robopercept.sim.render_gl` reproduce it bit for bit.
    """
    with np.errstate(over="ignore"):
        return _hash32(ix, iy, salt)


def _hash32(ix: np.ndarray, iy: np.ndarray, salt: int) -> np.ndarray:
    h = (
        np.asarray(ix).astype(np.int64).astype(np.uint32) * np.uint32(374761393)
        + np.asarray(iy).astype(np.int64).astype(np.uint32) * np.uint32(668265263)
        + np.uint32((salt * 2147483647) & 0xFFFFFFFF)
    )
    h = (h ^ (h >> np.uint32(13))) * np.uint32(1274126177)
    h = h ^ (h >> np.uint32(16))
    return (h & np.uint32(0xFFFFFF)).astype(np.float64) / float(0x1000000)


def _value_noise(u: np.ndarray, v: np.ndarray, salt: int = 0) -> np.ndarray:
    """Smooth value noise in [0, 1) with unit lattice spacing."""
    iu, iv = np.floor(u), np.floor(v)
    fu, fv = u - iu, v - iv
    fu, fv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
    a, b = _hash(iu, iv, salt), _hash(iu + 1, iv, salt)
    c, d = _hash(iu, iv + 1, salt), _hash(iu + 1, iv + 1, salt)
    return (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv


def texture(name: str, u: np.ndarray, v: np.ndarray, scale: float | np.ndarray = 0.5) -> np.ndarray:
    """Brightness multiplier (about 0.5..1.25) of texture ``name`` at surface coordinates ``u, v`` m;
    ``scale`` (texture period, m) may be a scalar or one value per point."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if name == "plain":
        return np.ones(np.broadcast(u, v).shape)
    if name == "plaster":
        return 0.9 + 0.12 * _value_noise(u / 0.15, v / 0.15, 1)
    if name == "concrete":
        return (
            0.78
            + 0.14 * _value_noise(u / 0.4, v / 0.4, 2)
            + 0.1 * _value_noise(u / 0.05, v / 0.05, 3)
        )
    if name == "carpet":
        return 0.8 + 0.2 * _value_noise(u / 0.03, v / 0.03, 4)
    if name == "wood":
        grain = np.sin(
            2 * np.pi * (v / (scale * 0.08) + 0.8 * _value_noise(u / (scale * 2), v / scale, 5))
        )
        return 0.88 + 0.12 * grain
    if name == "tiles":
        fu, fv = np.mod(u / scale, 1.0), np.mod(v / scale, 1.0)
        grout = (np.minimum(fu, 1 - fu) < 0.02 / scale) | (np.minimum(fv, 1 - fv) < 0.02 / scale)
        tile = 0.9 + 0.15 * _hash(np.floor(u / scale), np.floor(v / scale), 6)
        return np.where(grout, 0.6, tile)
    if name == "brick":
        hb = scale / 3.0
        row = np.floor(v / hb)
        uu = u / scale + 0.5 * np.mod(row, 2)
        fu, fv = np.mod(uu, 1.0), np.mod(v / hb, 1.0)
        mortar = (fu < 0.04) | (fv < 0.1)
        brick = 0.8 + 0.25 * _hash(np.floor(uu), row, 7)
        return np.where(mortar, 1.25, brick)
    if name == "poster":
        return (
            0.55
            + 0.35 * (np.sin(u * 9.0) * np.cos(v * 7.0) > 0)
            + 0.2 * _value_noise(u / 0.05, v / 0.05, 8)
        )
    raise ValueError(f"unknown texture {name!r}")


def checker(x: np.ndarray, y: np.ndarray, board: tuple[int, int], square: float) -> np.ndarray:
    """Chessboard brightness at target-plane coordinates ``x`` (right), ``y`` (up) m from its centre:
    black squares 0.15, white 1.0 (squares span ``(cols + 1) x (rows + 1)``, white border outside)."""
    cols, rows = board
    i = np.floor(x / square + (cols + 1) / 2)
    j = np.floor((rows + 1) / 2 - y / square)
    inside = (i >= 0) & (i <= cols) & (j >= 0) & (j <= rows)
    black = inside & (np.mod(i + j, 2) == 0)
    return np.where(black, 0.15, 1.0)


def shade(distance: np.ndarray) -> np.ndarray:
    """Distance attenuation of brightness (1 at 0 m, 0.5 at about 12 m)."""
    return 1.0 / (1.0 + 0.08 * np.asarray(distance))
