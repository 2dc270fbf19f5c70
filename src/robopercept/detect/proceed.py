"""``ProceedGate``: the drone's go/no-go signal for the planner.

``proceed`` becomes true once a person has been detected with ``score >= threshold`` in
``k_consecutive`` consecutive frames, and stays true. Without a detector there is no signal:
the gate refuses to be built (a safety signal must not fire by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from robopercept.core.errors import InvalidInputError
from robopercept.types import Detections

__all__ = ["ProceedGate"]


@dataclass
class ProceedGate:
    """Go/no-go from per-frame person detections.

    Parameters
    ----------
    threshold : float
        Minimum detection score that counts as a person (same scale as the detector's scores).
    k_consecutive : int
        Consecutive frames with such a person before ``proceed`` (>= 1).
    """

    threshold: float = 0.6
    k_consecutive: int = 3
    proceed: bool = field(default=False, init=False)
    #: 1-based count of the frame at which ``proceed`` became true (-1: not yet)
    first_frame: int = field(default=-1, init=False)
    streak: int = field(default=0, init=False)
    frames: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.threshold, (int, float)) and math.isfinite(self.threshold)):
            raise InvalidInputError(
                f"person threshold: expected a finite number, got {self.threshold!r}"
            )
        if isinstance(self.k_consecutive, bool) or not isinstance(self.k_consecutive, int):
            raise InvalidInputError(f"k: expected an integer >= 1, got {self.k_consecutive!r}")
        if self.k_consecutive < 1:
            raise InvalidInputError(
                f"k: expected at least 1 consecutive frame, got {self.k_consecutive}"
            )

    def strong(self, persons: Detections) -> Detections:
        """The detections that count (``score >= threshold``)."""
        return persons[persons.score >= self.threshold]

    def update(self, persons: Detections) -> bool:
        """Feed one frame's person detections; returns ``proceed``."""
        self.frames += 1
        self.streak = self.streak + 1 if len(self.strong(persons)) else 0
        if self.streak >= self.k_consecutive and not self.proceed:
            self.proceed, self.first_frame = True, self.frames
        return self.proceed
