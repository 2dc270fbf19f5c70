"""Click parameter types that refuse NaN, infinities and out-of-range numbers with one line."""

from __future__ import annotations

import math
from typing import Any

import click

__all__ = ["Number"]


class Number(click.ParamType):
    """A finite ``int`` or ``float`` in ``[low, high]`` (``low_open``: ``low`` excluded)."""

    def __init__(
        self,
        kind: type = float,
        low: float | None = None,
        high: float | None = None,
        *,
        low_open: bool = False,
    ) -> None:
        self.kind, self.low, self.high, self.low_open = kind, low, high, low_open
        self.name = "integer" if kind is int else "number"

    def _range(self) -> str:
        lo = (
            "" if self.low is None else (f"> {self.low:g}" if self.low_open else f">= {self.low:g}")
        )
        hi = "" if self.high is None else f"<= {self.high:g}"
        return " and ".join(p for p in (lo, hi) if p)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, self.kind) and not isinstance(value, bool):
            v = value
        else:
            try:
                v = self.kind(str(value).strip())
            except ValueError:
                self.fail(
                    f"expected {'an integer' if self.kind is int else 'a number'}, got {value!r}",
                    param,
                    ctx,
                )
        if isinstance(v, float) and not math.isfinite(v):
            self.fail(f"expected a finite number, got {value!r}", param, ctx)
        too_low = self.low is not None and (v <= self.low if self.low_open else v < self.low)
        too_high = self.high is not None and v > self.high
        if too_low or too_high:
            self.fail(f"expected a value {self._range()}, got {value!r}", param, ctx)
        return v
