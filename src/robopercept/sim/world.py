"""Worlds: walls, furniture, landmarks, planar targets and lighting, loaded from YAML with errors
that name the file, the key and the line.

Colours in YAML are RGB 0..255 (what people write); images produced from them are BGR like every
other image in robopercept. Lengths are m, angles rad.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE2, SE3, SO3
from robopercept.sim._yaml import MarkedDict, Where, load_marked
from robopercept.types import GridMap, Landmarks

__all__ = [
    "SCENARIOS",
    "Box",
    "Light",
    "RobotSpec",
    "Surface",
    "Target",
    "Wall",
    "Window",
    "World",
    "load_scenario",
    "load_world",
]

SCENARIOS = ("office", "store", "facade")
TEXTURES = ("plain", "plaster", "brick", "wood", "tiles", "carpet", "concrete", "checker", "poster")

# target frame at yaw 0: local x (right) = world +y, local y (up) = world +z, normal (local z) = world +x
_TARGET_BASE = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class Surface:
    color: np.ndarray  # (3,) RGB 0..255
    texture: str = "plain"
    scale: float = 0.5  # texture period in m


@dataclass(frozen=True)
class Wall:
    points: np.ndarray  # (K, 2) polyline
    height: float
    surface: Surface


@dataclass(frozen=True)
class Box:
    """Cuboid standing on the floor: furniture, shelves, product stacks or people-sized figures."""

    center: np.ndarray  # (2,)
    size: np.ndarray  # (2,) extent along its own x and y
    height: float
    yaw: float
    surface: Surface
    kind: str = "furniture"
    z0: float = 0.0  # bottom height (stacked boxes)

    def footprint(self) -> np.ndarray:
        """Corners ``(4, 2)`` counter-clockwise."""
        hx, hy = self.size / 2
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        return local @ np.array([[c, s], [-s, c]]) + self.center


@dataclass(frozen=True)
class Window:
    center: np.ndarray  # (2,) in the target plane, m from the target centre (x right, y up)
    size: np.ndarray  # (2,) width, height m

    @property
    def area(self) -> float:
        return float(self.size[0] * self.size[1])


@dataclass(frozen=True)
class Target:
    """A planar rectangle in 3-D: ``world_T_target`` maps local (x right, y up, z = normal toward
    the viewer) to the world; ``size`` is (width, height) m."""

    kind: str
    world_T_target: SE3
    size: np.ndarray
    surface: Surface
    windows: tuple[Window, ...] = ()
    board: tuple[int, int] | None = None
    square: float = 0.0
    solid: bool = False  # also blocks range sensors (its bottom edge is a wall)
    window_surface: Surface | None = None  # the windows' glass (None: dark blue-grey)

    def corners_local(self) -> np.ndarray:
        w, h = self.size / 2
        return np.array([[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]])

    def board_points_world(self) -> np.ndarray:
        """Inner chessboard corners ``(cols * rows, 3)`` in OpenCV's order (row-major, top row first)."""
        if self.board is None:
            raise InvalidInputError(f"target of kind {self.kind!r} has no chessboard")
        cols, rows = self.board
        i, j = np.meshgrid(np.arange(cols), np.arange(rows))
        x = (i.ravel() - (cols - 1) / 2) * self.square
        y = ((rows - 1) / 2 - j.ravel()) * self.square
        return self.world_T_target.act(np.stack([x, y, np.zeros_like(x)], 1))


@dataclass(frozen=True)
class Light:
    region: np.ndarray  # (4,) x0 y0 x1 y1
    level: float


@dataclass(frozen=True)
class RobotSpec:
    start: np.ndarray  # (3,) x y theta
    waypoints: np.ndarray  # (K, 2)
    speed: float = 0.5
    turn_rate: float = 1.0
    radius: float = 0.2


@dataclass
class World:
    name: str
    walls: list[Wall] = field(default_factory=list)
    boxes: list[Box] = field(default_factory=list)
    landmarks: Landmarks = field(default_factory=Landmarks.empty)
    landmark_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    landmark_height: np.ndarray = field(default_factory=lambda: np.zeros(0))
    landmark_color: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    targets: list[Target] = field(default_factory=list)
    lights: list[Light] = field(default_factory=list)
    floor: Surface = field(
        default_factory=lambda: Surface(np.array([150.0, 150.0, 150.0]), "tiles", 0.5)
    )
    ceiling: Surface = field(
        default_factory=lambda: Surface(np.array([235.0, 235.0, 235.0]), "plain", 1.0)
    )
    ceiling_height: float = 2.6
    ambient: float = 1.0
    robot: RobotSpec | None = None
    #: sensor overrides from the YAML ``sensors`` section: ``laser``, ``landmarks``, ``panorama``
    sensors: dict[str, Any] = field(default_factory=dict)
    source: str = "<memory>"

    # geometry for range sensors ---------------------------------------------------------------
    def obstacles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Segments ``(S, 4)``, their heights ``(S,)`` and owner labels ``(S,)`` (wall/box/target
        index encoded as ``kind * 10000 + index``); read-only arrays."""
        return self._geometry()[:3]

    def _geometry(self) -> tuple[np.ndarray, ...]:
        """:meth:`obstacles` and the box footprints ``(B, 4, 2)``, computed once while the wall,
        box and target lists hold the same objects (they are frozen; a simulation step asks
        several times)."""
        key = (*self.walls, None, *self.boxes, None, *self.targets)
        cached = self.__dict__.get("_geometry_cache")
        if (
            cached is not None
            and len(cached[0]) == len(key)
            and all(a is b for a, b in zip(cached[0], key, strict=True))
        ):
            return cached[1]
        out = (*self._obstacles(), np.array([b.footprint() for b in self.boxes]).reshape(-1, 4, 2))
        for a in out:
            a.flags.writeable = False
        self.__dict__["_geometry_cache"] = (key, out)
        return out

    def _obstacles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        segs, heights, owner = [], [], []
        for i, w in enumerate(self.walls):
            p = w.points
            segs.append(np.concatenate([p[:-1], p[1:]], axis=1))
            heights.append(np.full(len(p) - 1, w.height))
            owner.append(np.full(len(p) - 1, i))
        for i, b in enumerate(self.boxes):
            f = b.footprint()
            segs.append(np.concatenate([f, np.roll(f, -1, axis=0)], axis=1))
            heights.append(np.full(4, b.z0 + b.height))
            owner.append(np.full(4, 10000 + i))
        for i, t in enumerate(self.targets):
            if t.solid:
                c = t.world_T_target.act(t.corners_local()[:2])
                segs.append(np.array([[c[0, 0], c[0, 1], c[1, 0], c[1, 1]]]))
                heights.append(
                    np.array([float(t.world_T_target.act(t.corners_local())[:, 2].max())])
                )
                owner.append(np.array([20000 + i]))
        if not segs:
            return np.zeros((0, 4)), np.zeros(0), np.zeros(0, dtype=np.int64)
        return np.concatenate(segs), np.concatenate(heights), np.concatenate(owner).astype(np.int64)

    def circles(self) -> tuple[np.ndarray, np.ndarray]:
        """Landmark cylinders ``(C, 3)`` as ``x y radius`` and their heights ``(C,)``."""
        return np.concatenate(
            [self.landmarks.xy, self.landmark_radius[:, None]], axis=1
        ), self.landmark_height

    def inside_solid(self, xy: np.ndarray) -> np.ndarray:
        """True ``(N,)`` for points ``(N, 2)`` inside a box footprint or a landmark cylinder."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        out = self._in_boxes(xy)
        if len(self.landmarks):
            d = np.linalg.norm(xy[:, None, :] - self.landmarks.xy[None], axis=2)
            out |= np.any(d <= self.landmark_radius[None], axis=1)
        return out

    def extent(self) -> np.ndarray:
        """Bounding box ``(2, 2)`` m (rows x, y; columns low, high) of walls and boxes."""
        segs, _, _ = self.obstacles()
        if not len(segs):
            raise InvalidInputError(f"world {self.name!r} has no walls or boxes to bound it")
        pts = np.concatenate([segs[:, :2], segs[:, 2:]])
        return np.stack([pts.min(0), pts.max(0)], axis=1)

    def occupancy(self, resolution: float = 0.05, margin: float = 0.0) -> GridMap:
        """Truth occupancy ``GridMap`` over :meth:`extent` grown by ``margin`` m: a cell is
        occupied when its centre is inside a solid or within half a cell diagonal of a wall or
        box edge (log-odds +-10)."""
        ext = self.extent() + np.array([[-margin, margin], [-margin, margin]])
        size = ext[:, 1] - ext[:, 0]
        w, h = (int(np.ceil(v / resolution)) for v in size)
        r, c = np.mgrid[0:h, 0:w]
        xy = np.stack([c.ravel(), r.ravel()], 1) * resolution + resolution / 2 + ext[:, 0]
        occ = (self.clearance(xy) <= resolution / np.sqrt(2)) | self.inside_solid(xy)
        return GridMap(
            SE2(*ext[:, 0], 0.0), resolution, log_odds=np.where(occ, 10.0, -10.0).reshape(h, w)
        )

    def light_level(self, xy: np.ndarray) -> np.ndarray:
        """Lighting multiplier at world points ``(N, 2)``: the first matching region, else ambient."""
        xy = np.atleast_2d(xy)
        out = np.full(len(xy), self.ambient)
        done = np.zeros(len(xy), dtype=bool)
        for light in self.lights:
            x0, y0, x1, y1 = light.region
            m = ~done & (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
            out[m] = light.level
            done |= m
        return out

    def clearance(self, xy: np.ndarray) -> np.ndarray:
        """Distance ``(N,)`` m from points to the nearest wall/box edge or landmark surface
        (negative inside a box footprint or a landmark)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        segs, _, _ = self.obstacles()
        d = np.full(len(xy), np.inf)
        if len(segs):
            a, b = segs[:, :2], segs[:, 2:]
            ab = b - a
            t = np.clip(
                np.einsum("nsk,sk->ns", xy[:, None, :] - a, ab)
                / np.maximum(np.sum(ab * ab, 1), 1e-18),
                0,
                1,
            )
            proj = a + t[..., None] * ab
            d = np.linalg.norm(xy[:, None, :] - proj, axis=2).min(axis=1)
        d = np.where(self._in_boxes(xy), -d, d)
        if len(self.landmarks):
            dl = (
                np.linalg.norm(xy[:, None, :] - self.landmarks.xy[None], axis=2)
                - self.landmark_radius[None]
            )
            d = np.minimum(d, dl.min(axis=1))
        return d

    def _in_boxes(self, xy: np.ndarray) -> np.ndarray:
        """True ``(N,)`` for points ``(N, 2)`` inside any box footprint."""
        fp = self._geometry()[3]
        if len(xy) * len(fp) > 1 << 16:  # many points: one box at a time bounds the memory
            out = np.zeros(len(xy), dtype=bool)
            for f in fp:
                out |= _in_footprint(f, xy)
            return out
        e = np.roll(fp, -1, axis=1) - fp  # (B, 4, 2) edges
        rel = xy[:, None, None, :] - fp[None]  # (N, B, 4, 2)
        cross = e[None, ..., 0] * rel[..., 1] - e[None, ..., 1] * rel[..., 0]
        return (cross >= 0).all(axis=2).any(axis=1)


def _in_footprint(f: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """True ``(N,)`` for points ``(N, 2)`` inside the counter-clockwise quadrilateral ``f (4, 2)``."""
    inside = np.ones(len(xy), dtype=bool)
    for k in range(4):
        e = f[(k + 1) % 4] - f[k]
        inside &= (e[0] * (xy[:, 1] - f[k, 1]) - e[1] * (xy[:, 0] - f[k, 0])) >= 0
    return inside


# ------------------------------------------------------------------------------------------------
# parsing


def _keys(
    node: Any, where: Where, required: tuple[str, ...], optional: tuple[str, ...]
) -> MarkedDict:
    if not isinstance(node, dict):
        raise where.error(f"expected a mapping, got {type(node).__name__}")
    for k in node:
        if k not in required and k not in optional:
            allowed = ", ".join((*required, *optional))
            raise where.error(f"unknown key (allowed: {allowed})", str(k))
    for k in required:
        if k not in node:
            raise where.error(f"missing required key {k!r}")
    return node  # type: ignore[return-value]


def _num(
    node: MarkedDict,
    key: str,
    where: Where,
    default: float | None = None,
    lo: float | None = None,
    positive: bool = False,
) -> float:
    if key not in node:
        if default is None:
            raise where.error("missing required key", key)
        return default
    v = node[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise where.error(f"expected a number, got {v!r}", key)
    if positive and v <= 0:
        raise where.error(f"expected a positive number, got {v!r}", key)
    if lo is not None and v < lo:
        raise where.error(f"expected >= {lo}, got {v!r}", key)
    return float(v)


def _vec(
    node: MarkedDict, key: str, where: Where, n: int | None, default: Any = None
) -> np.ndarray:
    if key not in node:
        if default is None:
            raise where.error("missing required key", key)
        return np.asarray(default, dtype=np.float64)
    v = node[key]
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise where.error(f"expected a list of numbers, got {v!r}", key) from None
    if n is not None and a.shape != (n,):
        raise where.error(f"expected {n} numbers, got {v!r}", key)
    if not np.all(np.isfinite(a)):
        raise where.error(f"expected finite numbers, got {v!r}", key)
    return a


def _points(node: MarkedDict, key: str, where: Where, min_len: int) -> np.ndarray:
    a = _vec(node, key, where, None)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < min_len:
        raise where.error(f"expected a list of at least {min_len} [x, y] points", key)
    return a


def _surface(
    node: MarkedDict,
    where: Where,
    default_color: tuple[float, float, float],
    default_texture: str = "plain",
) -> Surface:
    color = _vec(node, "color", where, 3, default_color)
    if np.any(color < 0) or np.any(color > 255):
        raise where.error(f"expected RGB values in 0..255, got {color.tolist()}", "color")
    tex = str(node.get("texture", default_texture))
    if tex not in TEXTURES:
        raise where.error(f"unknown texture {tex!r} (known: {', '.join(TEXTURES)})", "texture")
    return Surface(color, tex, _num(node, "texture_scale", where, 0.5, positive=True))


_SURF = ("color", "texture", "texture_scale")


def _parse(data: Any, root: Where) -> World:
    top = _keys(
        data,
        root,
        ("name",),
        (
            "ceiling_height",
            "ambient",
            "floor",
            "ceiling",
            "walls",
            "boxes",
            "landmarks",
            "targets",
            "lights",
            "robot",
            "sensors",
        ),
    )
    w = World(name=str(top["name"]), source=root.path)
    w.ceiling_height = _num(top, "ceiling_height", root, 2.6, positive=True)
    w.ambient = _num(top, "ambient", root, 1.0, positive=True)
    if "floor" in top:
        wh = root.child(top["floor"], "floor")
        w.floor = _surface(_keys(top["floor"], wh, (), _SURF), wh, (150, 150, 150), "tiles")
    if "ceiling" in top:
        wh = root.child(top["ceiling"], "ceiling")
        w.ceiling = _surface(_keys(top["ceiling"], wh, (), _SURF), wh, (235, 235, 235))
    for i, n in enumerate(top.get("walls") or []):
        wh = root.child(n, f"walls[{i}]")
        n = _keys(n, wh, ("points",), ("height", *_SURF))
        w.walls.append(
            Wall(
                _points(n, "points", wh, 2),
                _num(n, "height", wh, w.ceiling_height, positive=True),
                _surface(n, wh, (200, 195, 185), "plaster"),
            )
        )
    for i, n in enumerate(top.get("boxes") or []):
        wh = root.child(n, f"boxes[{i}]")
        n = _keys(n, wh, ("center", "size", "height"), ("yaw", "kind", "z0", *_SURF))
        size = _vec(n, "size", wh, 2)
        if np.any(size <= 0):
            raise wh.error(f"expected positive sizes, got {size.tolist()}", "size")
        kind = str(n.get("kind", "furniture"))
        if kind not in ("furniture", "person", "product"):
            raise wh.error(f"unknown kind {kind!r} (furniture, person, product)", "kind")
        w.boxes.append(
            Box(
                _vec(n, "center", wh, 2),
                size,
                _num(n, "height", wh, positive=True),
                _num(n, "yaw", wh, 0.0),
                _surface(n, wh, (130, 90, 60), "wood"),
                kind,
                _num(n, "z0", wh, 0.0, lo=0.0),
            )
        )
    ids, xy, rad, hei, col = [], [], [], [], []
    for i, n in enumerate(top.get("landmarks") or []):
        wh = root.child(n, f"landmarks[{i}]")
        n = _keys(n, wh, ("id", "xy"), ("radius", "height", "color"))
        if not isinstance(n["id"], int) or isinstance(n["id"], bool):
            raise wh.error(f"expected an integer id, got {n['id']!r}", "id")
        if not 0 <= n["id"] < 2**53:  # -1 means "unknown" in every log (reliability D34)
            raise wh.error(f"expected an id in 0 .. 2^53 - 1, got {n['id']}", "id")
        if n["id"] in ids:
            raise wh.error(f"duplicate landmark id {n['id']}", "id")
        ids.append(n["id"])
        xy.append(_vec(n, "xy", wh, 2))
        rad.append(_num(n, "radius", wh, 0.1, positive=True))
        hei.append(_num(n, "height", wh, 1.5, positive=True))
        col.append(_surface(n, wh, (220, 40, 40)).color)
    if ids:
        w.landmarks = Landmarks(np.array(ids), xy=np.array(xy))
        w.landmark_radius, w.landmark_height, w.landmark_color = (
            np.array(rad),
            np.array(hei),
            np.array(col),
        )
    for i, n in enumerate(top.get("targets") or []):
        w.targets.append(_target(n, root.child(n, f"targets[{i}]")))
    for i, n in enumerate(top.get("lights") or []):
        wh = root.child(n, f"lights[{i}]")
        n = _keys(n, wh, ("region", "level"), ())
        w.lights.append(Light(_vec(n, "region", wh, 4), _num(n, "level", wh, positive=True)))
    if "sensors" in top:
        w.sensors = _sensors(top["sensors"], root.child(top["sensors"], "sensors"))
    if "robot" in top:
        wh = root.child(top["robot"], "robot")
        n = _keys(top["robot"], wh, ("start",), ("waypoints", "speed", "turn_rate", "radius"))
        wps = _points(n, "waypoints", wh, 1) if "waypoints" in n else np.zeros((0, 2))
        w.robot = RobotSpec(
            _vec(n, "start", wh, 3),
            wps,
            _num(n, "speed", wh, 0.5, positive=True),
            _num(n, "turn_rate", wh, 1.0, positive=True),
            _num(n, "radius", wh, 0.2, positive=True),
        )
        _check_robot(w, wh)
    return w


def _sensors(node: Any, wh: Where) -> dict[str, Any]:
    """Sensor objects from ``sensors: {laser: {...}, landmarks: {...}, panorama: {...}}``; every
    value is checked by the sensor itself and a rejection names the key and its line."""
    import dataclasses

    from robopercept.sim.panorama import PanoramicCamera
    from robopercept.sim.sensors import LaserScanner, RangeBearingSensor

    kinds = {"laser": LaserScanner, "landmarks": RangeBearingSensor, "panorama": PanoramicCamera}
    node = _keys(node, wh, (), tuple(kinds))
    out: dict[str, Any] = {}
    for name, cls in kinds.items():
        if name not in node:
            continue
        sw = wh.child(node[name], name)
        fields = {f.name: f.type for f in dataclasses.fields(cls)}
        n = _keys(node[name], sw, (), tuple(fields))
        kw: dict[str, Any] = {}
        for k, v in n.items():
            if k == "identities":
                if not isinstance(v, bool):
                    raise sw.error(f"expected true or false, got {v!r}", k)
                kw[k] = v
            elif k in ("beams", "width", "height"):
                if not isinstance(v, int) or isinstance(v, bool):
                    raise sw.error(f"expected an integer, got {v!r}", k)
                kw[k] = v
            else:
                kw[k] = _num(n, k, sw)
        try:
            out[name] = cls(**kw)
        except InvalidInputError as exc:
            bad = next((k for k in n if k in str(exc)), None)
            raise sw.error(str(exc).split(": ", 1)[-1], bad) from None
    return out


def _target(n: Any, wh: Where) -> Target:
    n = _keys(
        n, wh, ("kind", "position"), ("rpy", "size", "windows", "board", "square", "solid", *_SURF)
    )
    kind = str(n["kind"])
    if kind not in ("facade", "chessboard", "poster"):
        raise wh.error(f"unknown kind {kind!r} (facade, chessboard, poster)", "kind")
    rpy = _vec(n, "rpy", wh, 3, (0.0, 0.0, 0.0))
    T = SE3(SO3.from_rpy(*rpy) @ SO3(_TARGET_BASE), _vec(n, "position", wh, 3))
    board, square = None, 0.0
    if kind == "chessboard":
        b = _vec(n, "board", wh, 2)
        if np.any(b < 3) or np.any(b != np.round(b)):
            raise wh.error(f"expected integer inner corners >= 3, got {b.tolist()}", "board")
        board = (int(b[0]), int(b[1]))
        square = _num(n, "square", wh, positive=True)
        size = np.array(
            [(board[0] + 3) * square, (board[1] + 3) * square]
        )  # one-square white border
    else:
        size = _vec(n, "size", wh, 2)
        if np.any(size <= 0):
            raise wh.error(f"expected positive width and height, got {size.tolist()}", "size")
    windows = []
    for j, m in enumerate(n.get("windows") or []):
        ww = wh.child(m, f"windows[{j}]")
        m = _keys(m, ww, ("center", "size"), ())
        win = Window(_vec(m, "center", ww, 2), _vec(m, "size", ww, 2))
        if np.any(np.abs(win.center) + win.size / 2 > size / 2 + 1e-9) or np.any(win.size <= 0):
            raise ww.error(
                f"window of size {win.size.tolist()} at {win.center.tolist()} does not fit the {size.tolist()} m target"
            )
        windows.append(win)
    default_tex = {"facade": "brick", "chessboard": "checker", "poster": "poster"}[kind]
    return Target(
        kind,
        T,
        size,
        _surface(n, wh, (200, 120, 90) if kind == "facade" else (255, 255, 255), default_tex),
        tuple(windows),
        board,
        square,
        bool(n.get("solid", kind == "facade")),
    )


def _check_robot(w: World, wh: Where) -> None:
    r = w.robot
    assert r is not None
    pts = np.concatenate([r.start[None, :2], r.waypoints])
    clear = w.clearance(pts)
    for k, c in enumerate(clear):
        if c < r.radius:
            key = "start" if k == 0 else "waypoints"
            what = "start" if k == 0 else f"waypoint {k - 1}"
            raise wh.error(
                f"robot {what} at {pts[k].tolist()} is inside or within the robot radius {r.radius} m of a wall or obstacle (clearance {c:.3f} m)",
                key,
            )
    segs, _, _ = w.obstacles()
    from robopercept.sim.raycast import segments_intersect

    for k in range(len(pts) - 1):
        hit = segments_intersect(pts[k], pts[k + 1], segs)
        if hit >= 0:
            raise wh.error(
                f"path from {pts[k].tolist()} to {pts[k + 1].tolist()} crosses obstacle segment {segs[hit].tolist()}",
                "waypoints",
            )
        n = max(2, int(np.ceil(np.linalg.norm(pts[k + 1] - pts[k]) / 0.05)))
        along = pts[k] + np.linspace(0, 1, n)[:, None] * (pts[k + 1] - pts[k])
        c = w.clearance(along)
        if c.min() < r.radius:
            j = int(np.argmin(c))
            raise wh.error(
                f"path from {pts[k].tolist()} to {pts[k + 1].tolist()} passes {c[j]:.3f} m from an obstacle at {np.round(along[j], 3).tolist()} (robot radius {r.radius} m)",
                "waypoints",
            )


def load_world(path: str | Path) -> World:
    """Load a world YAML file; every error names the file, the key and its line."""
    data, root = load_marked(path)
    return _parse(data, root)


def load_scenario(name: str) -> World:
    """One of the packaged scenarios (:data:`SCENARIOS`), or a path to a world YAML file."""
    if name in SCENARIOS:
        ref = resources.files("robopercept.sim") / "scenarios" / f"{name}.yaml"
        data, root = load_marked(f"<scenario {name}>", ref.read_text(encoding="utf-8"))
        return _parse(data, root)
    p = Path(name)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return load_world(p)
    raise InvalidInputError(
        f"scenario: expected one of {', '.join(SCENARIOS)} or a world YAML file, got {name!r}"
    )
