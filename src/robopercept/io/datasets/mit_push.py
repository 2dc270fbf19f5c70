"""MIT MCube planar-pushing recordings (Yu et al., IROS 2016): force at the pusher + Vicon pose.

Each ``.h5`` holds ``tip_pose``, ``object_pose`` and ``ft_wrench`` (N x 4, first column a Unix
time in s). The three streams are **not** sample-synchronous: every accessor here works on a
stream's own time column. The push parameters are parsed from the original file name
(``..._a=<accel>_v=<mm/s>_i=<side>_s=<position>_t=<angle>.h5``). Needs the ``[h5]`` extra.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robopercept.core.errors import DatasetFormatError
from robopercept.core.extras import require

__all__ = ["PushRecording", "load_mit_pushes", "read_mit_push"]

_STREAMS = ("tip_pose", "object_pose", "ft_wrench")
_NAME = re.compile(
    r"shape=(?P<shape>[^_]+)_a=(?P<a>[-\d.e]+)_v=(?P<v>[-\d.e]+)_i=(?P<i>[-\d.e]+)"
    r"_s=(?P<s>[-\d.e]+)_t=(?P<t>[-\d.e]+)\.h5$"
)
#: most rows a stream may hold (a 5 s push at 250 Hz has ~1,400)
MAX_ROWS = 10_000_000
#: s a stream's time may step back before the file is refused (sorted below it)
MAX_BACKSTEP = 0.1


@dataclass(frozen=True)
class PushRecording:
    """One push: the three streams (each ``(N, 4)``: Unix s, then values) and its parameters.

    Attributes
    ----------
    tip_pose : (N, 4)
        t, x, y (m), theta (rad) of the pusher tip.
    object_pose : (M, 4)
        t, x, y (m), theta (rad) of the object (Vicon).
    ft_wrench : (K, 4)
        t, f_x, f_y (N), tau_z (N m) at the pusher.
    shape : str
        Object shape name (``rect1``, ``ellip1``, ...; ``""`` if the name does not say).
    speed : float
        Pusher speed in m/s from the file name (NaN if unknown).
    reordered : int
        Samples whose stamp stepped back (by less than ``MAX_BACKSTEP``) and were sorted into
        place; repeated stamps are dropped.
    """

    path: Path
    tip_pose: np.ndarray
    object_pose: np.ndarray
    ft_wrench: np.ndarray
    shape: str = ""
    speed: float = float("nan")
    acceleration: float = float("nan")
    side: float = float("nan")
    contact_position: float = float("nan")
    angle: float = float("nan")
    reordered: int = 0

    @property
    def name(self) -> str:
        """File name."""
        return self.path.name

    @property
    def force_stamps(self) -> np.ndarray:
        """(K,) Unix s of the force samples."""
        return self.ft_wrench[:, 0]

    @property
    def force(self) -> np.ndarray:
        """(K,) N: in-plane force magnitude ``hypot(f_x, f_y)``."""
        return np.hypot(self.ft_wrench[:, 1], self.ft_wrench[:, 2])

    def object_displacement(self, baseline: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
        """``(stamps, d)``: object displacement (m) per Vicon sample.

        Measured from the object's mean pose over the first ``baseline`` s.
        """
        op = self.object_pose
        ref = op[op[:, 0] <= op[0, 0] + baseline, 1:3].mean(axis=0)
        return op[:, 0], np.hypot(op[:, 1] - ref[0], op[:, 2] - ref[1])

    def motion_onset(self, distance: float = 5e-4, baseline: float = 0.05) -> float | None:
        """Unix s at which the object has first moved ``distance`` m (Vicon), or None.

        Linearly interpolated between samples.
        """
        t, d = self.object_displacement(baseline)
        over = np.flatnonzero(d >= distance)
        if over.size == 0:
            return None
        i = int(over[0])
        if i == 0:
            return float(t[0])
        w = (distance - d[i - 1]) / max(d[i] - d[i - 1], 1e-12)
        return float(t[i - 1] + w * (t[i] - t[i - 1]))


def _params(name: str) -> dict[str, float | str]:
    m = _NAME.search(name)
    if m is None:
        return {}
    try:
        return {
            "shape": m.group("shape"),
            "speed": float(m.group("v")) / 1000.0,
            "acceleration": float(m.group("a")),
            "side": float(m.group("i")),
            "contact_position": float(m.group("s")),
            "angle": float(m.group("t")),
        }
    except ValueError:
        return {}


def read_mit_push(path: str | os.PathLike[str]) -> PushRecording:
    """Read one MCube push ``.h5`` (see the module docstring); validates every stream."""
    h5py = require("h5py", "h5", "reading MIT push .h5 files")
    p = Path(path)
    try:
        f = h5py.File(p, "r")
    except (OSError, ValueError) as e:
        raise DatasetFormatError(f"not a readable HDF5 file ({e})", p) from None
    try:
        return _read_open(p, f, h5py)
    except (OSError, RuntimeError, KeyError, TypeError, ValueError) as e:
        if isinstance(e, DatasetFormatError):
            raise
        # fuzzing: a corrupt file's internals fail on any access (h5py raises RuntimeError,
        # KeyError, OSError ...)
        raise DatasetFormatError(f"corrupt HDF5 file ({type(e).__name__}: {e})", p) from None


def _read_open(p: Path, f: object, h5py: object) -> PushRecording:
    streams: dict[str, np.ndarray] = {}
    reordered = 0
    with f:  # type: ignore[attr-defined]
        for k in _STREAMS:
            if k not in f or not isinstance(f[k], h5py.Dataset):
                raise DatasetFormatError(
                    f"missing dataset {k!r} (an MCube push file has {', '.join(_STREAMS)}; "
                    f"this one has {sorted(f.keys())})",
                    p,
                )
            d = f[k]
            if d.ndim != 2 or d.shape[1] != 4 or not 2 <= d.shape[0] <= MAX_ROWS:
                raise DatasetFormatError(
                    f"dataset {k!r} must be (N >= 2, 4) rows of t + 3 values, got {d.shape}", p
                )
            if d.dtype.kind not in "fiu":
                raise DatasetFormatError(f"dataset {k!r} must be numeric, got {d.dtype}", p)
            a = np.asarray(d[()], dtype=float)
            if not np.all(np.isfinite(a)):
                row = int(np.argmax(~np.all(np.isfinite(a), axis=1)))
                raise DatasetFormatError(f"dataset {k!r} row {row} is not finite", p)
            dt = np.diff(a[:, 0])
            if np.any(dt < -MAX_BACKSTEP):
                row = int(np.argmax(dt < -MAX_BACKSTEP)) + 1
                raise DatasetFormatError(
                    f"dataset {k!r}: time jumps back by {-dt[row - 1]:.3f} s at row {row}",
                    p,
                )
            if np.any(dt <= 0):
                # real files: Vicon stamps step back by up to ~2 ms now and then (the
                # recording's network jitter); sort them and drop repeated stamps
                a = a[np.argsort(a[:, 0], kind="stable")]
                keep = np.concatenate([[True], np.diff(a[:, 0]) > 0])
                reordered += int(np.sum(dt <= 0))
                a = a[keep]
            streams[k] = a
    return PushRecording(p, **streams, reordered=reordered, **_params(p.name))  # type: ignore[arg-type]


def load_mit_pushes(folder: str | os.PathLike[str]) -> list[PushRecording]:
    """Every ``*.h5`` push in ``folder`` (sorted by name); a file that is not one raises."""
    d = Path(folder)
    if d.is_file():
        return [read_mit_push(d)]
    if not d.is_dir():
        raise DatasetFormatError("no such file or folder", d)
    files = sorted(d.glob("*.h5"))
    if not files:
        raise DatasetFormatError("folder has no .h5 push files", d)
    return [read_mit_push(p) for p in files]
