"""ViSP ``.cao`` CAD models: read, write, transform and merge.

The format (ViSP's model-based tracker; text, metres, object frame): a ``V1`` header; optional
``load("other.cao")`` lines (sub-models, paths relative to the file; an optional
``t=[x y z]`` and ``tu=[x y z]`` place the sub-model); then, each as a count followed by that
many entries, one per line: 3-D points ``X Y Z``; 3-D lines ``i j`` (point indices); faces from
lines ``n l1 .. ln``; faces from points ``n p1 .. pn`` (counter-clockwise seen from outside:
``(p1 - p0) x (p2 - p0)`` is the outward normal); cylinders ``p1 p2 radius`` (axis points);
circles ``radius centre p1 p2`` (two points on the circle's plane). Entries may end with
parameters ``name=...`` (quoted when it has spaces), ``useLod=true|false``,
``minLineLengthThreshold=...``, ``minPolygonAreaThreshold=...``. ``#`` starts a comment,
anywhere on a line; blank lines are ignored. Files may stop after any section (old files end
after the faces from points): the missing sections are empty.

Errors name the file and line (:class:`robopercept.core.errors.DatasetFormatError`); indices out
of range, missing counts and non-numbers are refused.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robopercept.core.atomic import atomic_write_text
from robopercept.core.errors import DatasetFormatError, InvalidInputError
from robopercept.geometry import SE3, SO3

__all__ = [
    "CaoCircle",
    "CaoCylinder",
    "CaoFace",
    "CaoLine",
    "CaoLoad",
    "CaoModel",
    "cuboid_model",
    "parse_cao",
    "read_cao",
    "write_cao",
]

Params = dict[str, str]


@dataclass(frozen=True)
class CaoLine:
    """A 3-D line between points ``i`` and ``j``."""

    i: int
    j: int
    params: Params = field(default_factory=dict)


@dataclass(frozen=True)
class CaoFace:
    """A planar face: line indices (faces from lines) or point indices (faces from points)."""

    indices: tuple[int, ...]
    params: Params = field(default_factory=dict)

    @property
    def name(self) -> str | None:
        """The face's ``name`` parameter, if any."""
        return self.params.get("name")


@dataclass(frozen=True)
class CaoCylinder:
    """A cylinder of ``radius`` m around the axis through points ``p1`` and ``p2``."""

    p1: int
    p2: int
    radius: float
    params: Params = field(default_factory=dict)


@dataclass(frozen=True)
class CaoCircle:
    """A circle of ``radius`` m around point ``center``, in the plane through ``p1``, ``p2``."""

    radius: float
    center: int
    p1: int
    p2: int
    params: Params = field(default_factory=dict)


@dataclass(frozen=True)
class CaoLoad:
    """A ``load()`` of a sub-model: its path as written and its placement ``t`` m, ``tu`` rad."""

    path: str
    t: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tu: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def pose(self) -> SE3:
        """``model_T_submodel``."""
        return SE3(SO3.exp(self.tu), np.asarray(self.t, float))


@dataclass(frozen=True)
class CaoModel:
    """A ``.cao`` model: points ``(N, 3)`` m and the primitives that index them."""

    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    lines: tuple[CaoLine, ...] = ()
    line_faces: tuple[CaoFace, ...] = ()
    point_faces: tuple[CaoFace, ...] = ()
    cylinders: tuple[CaoCylinder, ...] = ()
    circles: tuple[CaoCircle, ...] = ()
    loads: tuple[CaoLoad, ...] = ()

    def transformed(self, T: SE3) -> CaoModel:
        """The model with every point mapped by ``T`` (a sub-model placement or object pose)."""
        pts = T.act(self.points) if len(self.points) else self.points.copy()
        return dataclasses.replace(self, points=pts)

    def merged(self, *others: CaoModel) -> CaoModel:
        """One model of this and ``others`` (their indices shifted; their loads kept)."""
        out = self
        for o in others:
            n, nl = len(out.points), len(out.lines)
            out = CaoModel(
                np.concatenate([out.points, o.points]).reshape(-1, 3),
                out.lines + tuple(CaoLine(a.i + n, a.j + n, a.params) for a in o.lines),
                out.line_faces
                + tuple(CaoFace(tuple(i + nl for i in f.indices), f.params) for f in o.line_faces),
                out.point_faces
                + tuple(CaoFace(tuple(i + n for i in f.indices), f.params) for f in o.point_faces),
                out.cylinders
                + tuple(CaoCylinder(c.p1 + n, c.p2 + n, c.radius, c.params) for c in o.cylinders),
                out.circles
                + tuple(
                    CaoCircle(c.radius, c.center + n, c.p1 + n, c.p2 + n, c.params)
                    for c in o.circles
                ),
                out.loads + o.loads,
            )
        return out

    def polygons(self) -> list[np.ndarray]:
        """Every face as its vertices ``(K, 3)``, faces from points then faces from lines."""
        out = [self.points[list(f.indices)] for f in self.point_faces]
        for f in self.line_faces:
            out.append(self.points[_chain([self.lines[i] for i in f.indices])])
        return out

    def face_normals(self) -> np.ndarray:
        """Outward unit normals ``(F, 3)`` of the faces from points (Newell's method)."""
        out = []
        for f in self.point_faces:
            p = self.points[list(f.indices)]
            q = np.roll(p, -1, axis=0)
            n = np.array(
                [
                    np.sum((p[:, 1] - q[:, 1]) * (p[:, 2] + q[:, 2])),
                    np.sum((p[:, 2] - q[:, 2]) * (p[:, 0] + q[:, 0])),
                    np.sum((p[:, 0] - q[:, 0]) * (p[:, 1] + q[:, 1])),
                ]
            )
            out.append(n / max(np.linalg.norm(n), 1e-300))
        return np.array(out).reshape(-1, 3)

    def edges(self) -> np.ndarray:
        """Distinct point-index pairs ``(E, 2)`` of every line and face edge (i < j)."""
        pairs = [(a.i, a.j) for a in self.lines]
        for f in self.point_faces:
            idx = list(f.indices)
            pairs += list(zip(idx, idx[1:] + idx[:1], strict=True))
        e = np.sort(np.array(pairs, np.int64).reshape(-1, 2), axis=1)
        return np.unique(e, axis=0) if len(e) else e


def _chain(lines: list[CaoLine]) -> list[int]:
    """Point order of a closed face given by its lines (in any order and direction)."""
    if not lines:
        return []
    order = [lines[0].i, lines[0].j]
    rest = list(lines[1:])
    while rest:
        for k, a in enumerate(rest):
            if order[-1] in (a.i, a.j):
                order.append(a.j if a.i == order[-1] else a.i)
                rest.pop(k)
                break
        else:
            raise InvalidInputError("face from lines: its lines do not form a closed chain")
    return order[:-1] if order[-1] == order[0] else order


def cuboid_model(size: tuple[float, float, float], name: str = "block") -> CaoModel:
    """A cuboid of ``size`` (x, y, z) m centred on the origin, six named faces, normals out."""
    hx, hy, hz = (float(s) / 2 for s in size)
    pts = np.array(
        [[-hx, -hy, -hz], [hx, -hy, -hz], [hx, hy, -hz], [-hx, hy, -hz],
         [-hx, -hy, hz], [hx, -hy, hz], [hx, hy, hz], [-hx, hy, hz]]
    )  # fmt: skip
    faces = (
        ((0, 3, 2, 1), "bottom"),
        ((4, 5, 6, 7), "top"),
        ((0, 1, 5, 4), "side_front"),
        ((3, 7, 6, 2), "side_back"),
        ((0, 4, 7, 3), "end_left"),
        ((1, 2, 6, 5), "end_right"),
    )
    return CaoModel(pts, point_faces=tuple(CaoFace(f, {"name": f"{name}_{n}"}) for f, n in faces))


# ------------------------------------------------------------------------------------- reading

_LOAD = re.compile(r"^load\s*\(\s*\"([^\"]*)\"\s*(.*)\)\s*$|^load\s*\(\s*([^,\s)]+)\s*(.*)\)\s*$")
_VEC = re.compile(r"(t|tu)\s*=\s*\[([^\]]*)\]")


def _strip_comment(line: str) -> str:
    """``line`` without its ``#`` comment (a ``#`` inside double quotes is kept)."""
    quoted = False
    for k, ch in enumerate(line):
        if ch == '"':
            quoted = not quoted
        elif ch == "#" and not quoted:
            return line[:k]
    return line


class _Lines:
    def __init__(self, text: str, source: object) -> None:
        self.rows = [
            (k + 1, s)
            for k, raw in enumerate(text.splitlines())
            if (s := _strip_comment(raw).strip())
        ]
        self.pos = 0
        self.source = source

    def peek(self) -> tuple[int, str] | None:
        return self.rows[self.pos] if self.pos < len(self.rows) else None

    def next(self, what: str) -> tuple[int, str]:
        r = self.peek()
        if r is None:
            last = self.rows[-1][0] if self.rows else None
            raise DatasetFormatError(f"file ends where {what} was expected", self.source, last)
        self.pos += 1
        return r

    def error(self, line: int, message: str) -> DatasetFormatError:
        return DatasetFormatError(message, self.source, line)


def _tokens(lines: _Lines, line: int, text: str) -> tuple[list[str], Params]:
    """Numbers and ``key=value`` parameters of one entry."""
    try:
        toks = shlex.split(text, posix=True)
    except ValueError as exc:
        raise lines.error(line, f"cannot split {text!r} ({exc})") from None
    nums, params = [], {}
    for t in toks:
        if "=" in t:
            k, _, v = t.partition("=")
            params[k.strip()] = v.strip()
        elif params:
            raise lines.error(line, f"{t!r} after the parameters")
        else:
            nums.append(t)
    return nums, params


def _count(lines: _Lines, what: str) -> int:
    line, text = lines.next(f"the number of {what}")
    nums, params = _tokens(lines, line, text)
    if len(nums) != 1 or params:
        raise lines.error(line, f"expected the number of {what}, got {text!r}")
    try:
        n = int(nums[0])
    except ValueError:
        raise lines.error(line, f"expected the number of {what}, got {text!r}") from None
    if n < 0:
        raise lines.error(line, f"negative number of {what}: {n}")
    return n


def _ints(lines: _Lines, line: int, vals: list[str], what: str) -> list[int]:
    try:
        return [int(v) for v in vals]
    except ValueError:
        raise lines.error(line, f"{what}: expected integer indices, got {' '.join(vals)}") from None


def _floats(lines: _Lines, line: int, vals: list[str], what: str) -> list[float]:
    try:
        out = [float(v) for v in vals]
    except ValueError:
        raise lines.error(line, f"{what}: expected numbers, got {' '.join(vals)}") from None
    if not np.all(np.isfinite(out)):
        raise lines.error(line, f"{what}: not finite: {' '.join(vals)}")
    return out


def _section(lines: _Lines) -> bool:
    """True while there is more to read (old files stop after any section)."""
    return lines.peek() is not None


def parse_cao(text: str, source: object = "<string>") -> CaoModel:
    """Parse the text of a ``.cao`` file (sub-models are listed in ``loads``, not read)."""
    lines = _Lines(text, source)
    line, head = lines.next("the V1 header")
    if head.split()[0] != "V1":
        raise lines.error(line, f"expected the 'V1' header, got {head!r}")
    loads = []
    while (r := lines.peek()) is not None and r[1].startswith("load"):
        line, t = lines.next("load")
        m = _LOAD.match(t)
        if not m:
            raise lines.error(line, f'expected load("file.cao"), got {t!r}')
        path, rest = (m.group(1), m.group(2)) if m.group(1) is not None else m.groups()[2:]
        place = {"t": (0.0, 0.0, 0.0), "tu": (0.0, 0.0, 0.0)}
        for key, vec in _VEC.findall(rest or ""):
            v = _floats(lines, line, vec.replace(",", " ").split(), key)
            if len(v) != 3:
                raise lines.error(line, f"{key}: expected 3 numbers, got {len(v)}")
            place[key] = tuple(v)
        loads.append(CaoLoad(path, place["t"], place["tu"]))  # type: ignore[arg-type]
    n = _count(lines, "3D points")
    pts = []
    for _ in range(n):
        line, t = lines.next("a 3D point")
        nums, _ = _tokens(lines, line, t)
        if len(nums) != 3:
            raise lines.error(line, f"3D point: expected X Y Z, got {t!r}")
        pts.append(_floats(lines, line, nums, "3D point"))
    points = np.array(pts, float).reshape(-1, 3)

    def index(line: int, idx: list[int], limit: int, what: str) -> None:
        bad = [i for i in idx if not 0 <= i < limit]
        if bad:
            raise lines.error(line, f"{what}: index {bad[0]} out of range (0..{limit - 1})")

    out_lines, line_faces, point_faces, cylinders, circles = [], [], [], [], []
    if _section(lines):
        for _ in range(_count(lines, "3D lines")):
            line, t = lines.next("a 3D line")
            nums, params = _tokens(lines, line, t)
            if len(nums) != 2:
                raise lines.error(line, f"3D line: expected two point indices, got {t!r}")
            i, j = _ints(lines, line, nums, "3D line")
            index(line, [i, j], n, "3D line")
            out_lines.append(CaoLine(i, j, params))
    for what, target, limit in (
        ("faces from 3D lines", line_faces, len(out_lines)),
        ("faces from 3D points", point_faces, n),
    ):
        if not _section(lines):
            break
        for _ in range(_count(lines, what)):
            line, t = lines.next(f"a face ({what})")
            nums, params = _tokens(lines, line, t)
            idx = _ints(lines, line, nums, what)
            if not idx or idx[0] != len(idx) - 1 or idx[0] < 1:
                raise lines.error(line, f"{what}: expected 'n i1 .. in', got {t!r}")
            index(line, idx[1:], limit, what)
            target.append(CaoFace(tuple(idx[1:]), params))
    if _section(lines):
        for _ in range(_count(lines, "3D cylinders")):
            line, t = lines.next("a cylinder")
            nums, params = _tokens(lines, line, t)
            if len(nums) != 3:
                raise lines.error(line, f"cylinder: expected 'p1 p2 radius', got {t!r}")
            p1, p2 = _ints(lines, line, nums[:2], "cylinder")
            (radius,) = _floats(lines, line, nums[2:], "cylinder radius")
            index(line, [p1, p2], n, "cylinder")
            cylinders.append(CaoCylinder(p1, p2, radius, params))
    if _section(lines):
        for _ in range(_count(lines, "3D circles")):
            line, t = lines.next("a circle")
            nums, params = _tokens(lines, line, t)
            if len(nums) != 4:
                raise lines.error(line, f"circle: expected 'radius centre p1 p2', got {t!r}")
            (radius,) = _floats(lines, line, nums[:1], "circle radius")
            c, p1, p2 = _ints(lines, line, nums[1:], "circle")
            index(line, [c, p1, p2], n, "circle")
            circles.append(CaoCircle(radius, c, p1, p2, params))
    if (r := lines.peek()) is not None:
        raise lines.error(r[0], f"unexpected {r[1]!r} after the last section")
    return CaoModel(
        points,
        tuple(out_lines),
        tuple(line_faces),
        tuple(point_faces),
        tuple(cylinders),
        tuple(circles),
        tuple(loads),
    )


def read_cao(path: str | os.PathLike[str], resolve: bool = True) -> CaoModel:
    """Read a ``.cao`` file; with ``resolve`` its ``load()`` sub-models are read and merged.

    Sub-model paths are relative to the file that loads them, placed by their ``t``/``tu``;
    a sub-model that loads itself (directly or through others) is refused.
    """
    return _read(Path(path), resolve, ())


def _read(p: Path, resolve: bool, chain: tuple[Path, ...]) -> CaoModel:
    real = p.resolve()
    if real in chain:
        raise DatasetFormatError("load() cycle: " + " -> ".join(str(c) for c in (*chain, real)))
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetFormatError(f"cannot read ({exc})", p) from None
    model = parse_cao(text, p)
    if not resolve or not model.loads:
        return model
    out = dataclasses.replace(model, loads=())
    for ld in model.loads:
        sub = _read(p.parent / ld.path, True, (*chain, real))
        out = out.merged(sub.transformed(ld.pose))
    return out


# ------------------------------------------------------------------------------------- writing


def _fmt_params(params: Params) -> str:
    parts = []
    for k, v in params.items():
        parts.append(
            f'{k}="{v}"' if (not v or any(c.isspace() or c == "#" for c in v)) else f"{k}={v}"
        )
    return (" " + " ".join(parts)) if parts else ""


def _g(x: float) -> str:
    return f"{float(x):.9g}"


def write_cao(model: CaoModel, path: str | os.PathLike[str], comment: str | None = None) -> Path:
    """Write ``model`` as a V1 ``.cao`` file (atomically), every section with its header comment.

    Numbers keep 9 significant digits (sub-nanometre for models of a few metres).
    """
    out = ["V1"]
    if comment:
        out += [f"# {c}" for c in comment.splitlines()]
    for ld in model.loads:
        place = ""
        if any(ld.t) or any(ld.tu):
            place = f", t=[{' '.join(_g(v) for v in ld.t)}], tu=[{' '.join(_g(v) for v in ld.tu)}]"
        out.append(f'load("{ld.path}"{place})')
    out += ["# 3D Points", str(len(model.points))]
    out += [" ".join(_g(v) for v in p) for p in model.points]
    out += ["# 3D Lines", str(len(model.lines))]
    out += [f"{a.i} {a.j}{_fmt_params(a.params)}" for a in model.lines]
    for title, faces in (("Faces from 3D lines", model.line_faces), ("Faces from 3D points", model.point_faces)):  # fmt: skip
        out += [f"# {title}", str(len(faces))]
        out += [
            f"{len(f.indices)} {' '.join(str(i) for i in f.indices)}{_fmt_params(f.params)}"
            for f in faces
        ]
    out += ["# 3D cylinders", str(len(model.cylinders))]
    out += [f"{c.p1} {c.p2} {_g(c.radius)}{_fmt_params(c.params)}" for c in model.cylinders]
    out += ["# 3D circles", str(len(model.circles))]
    out += [
        f"{_g(c.radius)} {c.center} {c.p1} {c.p2}{_fmt_params(c.params)}" for c in model.circles
    ]
    return atomic_write_text(Path(path), "\n".join(out) + "\n")
