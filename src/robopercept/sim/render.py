"""3-D rendering: a textured-triangle z-buffer rasteriser in numpy with OpenCV's pinhole +
distortion model, giving colour, depth and an instance-id image.

The scene is rasterised on an ideal (distortion-free) pinhole canvas large enough to cover the
distorted image, at ``supersample`` x resolution, then warped through the exact lens model with
``cv2.remap`` and area-averaged, so edges and corners land where ``PinholeCamera.project`` puts
them. The loop runs over triangles; the work inside is vectorised over each triangle's pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robopercept.camera.pinhole import PinholeCamera
from robopercept.core.errors import InvalidInputError
from robopercept.geometry import SE3
from robopercept.sim.textures import TEXTURE_CODES, checker, shade, texture
from robopercept.sim.world import World

__all__ = ["Material", "RenderResult", "Scene", "render", "scene_from_world"]

_LIGHT_NUDGE = 0.01  # m towards the camera where the light level is looked up
_LIGHT_DIR = np.array([0.35, -0.5, 0.8]) / np.linalg.norm([0.35, -0.5, 0.8])


@dataclass(frozen=True)
class Material:
    """Base colour (RGB 0..255), procedural texture over the surface coordinates (m), or a
    chessboard (``board``, ``square``) centred on the surface's (0, 0)."""

    color: tuple[float, float, float]
    texture: str = "plain"
    scale: float = 0.5
    board: tuple[int, int] | None = None
    square: float = 0.0


@dataclass
class Scene:
    """Triangles with per-vertex surface coordinates ``uv`` (m) and per-face material and instance."""

    vertices: list[np.ndarray] = field(default_factory=list)
    faces: list[np.ndarray] = field(default_factory=list)
    uv: list[np.ndarray] = field(default_factory=list)
    face_material: list[np.ndarray] = field(default_factory=list)
    face_instance: list[np.ndarray] = field(default_factory=list)
    materials: list[Material] = field(default_factory=list)
    labels: dict[int, str] = field(default_factory=dict)
    world: World | None = None
    _nv: int = 0
    _arrays: tuple | None = field(default=None, repr=False)

    def material(self, m: Material) -> int:
        self.materials.append(m)
        return len(self.materials) - 1

    def instance(self, label: str) -> int:
        i = len(self.labels) + 1  # 0 = nothing
        self.labels[i] = label
        return i

    def add(
        self, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray, material: int, instance: int
    ) -> None:
        v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        self.vertices.append(v)
        self.faces.append(f + self._nv)
        self.uv.append(np.asarray(uv, dtype=np.float64).reshape(-1, 2))
        self.face_material.append(np.full(len(f), material))
        self.face_instance.append(np.full(len(f), instance))
        self._nv += len(v)

    def add_quad(self, corners: np.ndarray, uv: np.ndarray, material: int, instance: int) -> None:
        """Planar quad from 4 corners ``(4, 3)`` in order, with surface coordinates ``(4, 2)``."""
        self.add(corners, [[0, 1, 2], [0, 2, 3]], uv, material, instance)

    def add_cuboid(
        self,
        world_T_box: SE3,
        size: tuple[float, float, float],
        material: int,
        instance: int,
        bottom: bool = True,
    ) -> None:
        """Box of ``size`` (x, y, z) m centred on the origin of ``world_T_box``."""
        sx, sy, sz = (float(s) / 2 for s in size)
        c = np.array([[x, y, z] for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)])
        w = world_T_box.act(c)
        quads = [
            (0, 1, 3, 2, 2 * sx, 2 * sy),
            (4, 5, 7, 6, 2 * sx, 2 * sy),
            (0, 1, 5, 4, 2 * sx, 2 * sz),
            (2, 3, 7, 6, 2 * sx, 2 * sz),
            (0, 2, 6, 4, 2 * sy, 2 * sz),
            (1, 3, 7, 5, 2 * sy, 2 * sz),
        ]
        for k, (a, b, cc, d, du, dv) in enumerate(quads):
            if k == 0 and not bottom:
                continue
            self.add_quad(
                w[[a, b, cc, d]], [[0, 0], [du, 0], [du, dv], [0, dv]], material, instance
            )

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Vertices, faces, uv, face material and face instance, concatenated (cached until
        the next :meth:`add`)."""
        if not self.faces:
            raise InvalidInputError("Scene: nothing to render (no triangles)")
        if self._arrays is None or self._arrays[0] != len(self.faces):
            arrays = (
                np.concatenate(self.vertices),
                np.concatenate(self.faces),
                np.concatenate(self.uv),
                np.concatenate(self.face_material),
                np.concatenate(self.face_instance),
            )
            V, F = arrays[0], arrays[1]
            normal = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
            normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
            self._arrays = (len(self.faces), arrays, 0.65 + 0.35 * np.abs(normal @ _LIGHT_DIR))
        return self._arrays[1]

    def lambert(self) -> np.ndarray:
        """Per-face Lambert factor ``(F,)`` of the fixed light direction (cached with
        :meth:`arrays`)."""
        self.arrays()
        assert self._arrays is not None
        return self._arrays[2]


def scene_from_world(world: World, floor_extent: float | None = None) -> Scene:
    """Triangles of every wall, box, landmark cylinder, target (and its windows), floor and ceiling."""
    sc = Scene(world=world)
    segs = [w for w in world.walls]
    xs = [p for w in segs for p in w.points]
    for w in world.walls:
        m = sc.material(Material(tuple(w.surface.color), w.surface.texture, w.surface.scale))
        inst = sc.instance("wall")
        p = w.points
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        for k in range(len(p) - 1):
            a, b = p[k], p[k + 1]
            corners = np.array(
                [[a[0], a[1], 0], [b[0], b[1], 0], [b[0], b[1], w.height], [a[0], a[1], w.height]]
            )
            sc.add_quad(
                corners,
                [[along[k], 0], [along[k + 1], 0], [along[k + 1], w.height], [along[k], w.height]],
                m,
                inst,
            )
    for i, b in enumerate(world.boxes):
        m = sc.material(Material(tuple(b.surface.color), b.surface.texture, b.surface.scale))
        from robopercept.geometry import SO3

        T = SE3(SO3.exp([0, 0, b.yaw]), [b.center[0], b.center[1], b.z0 + b.height / 2])
        sc.add_cuboid(
            T, (b.size[0], b.size[1], b.height), m, sc.instance(f"{b.kind}:{i}"), bottom=False
        )
    n_side = 16
    th = np.linspace(0, 2 * np.pi, n_side + 1)
    for i, lid in enumerate(world.landmarks.ids):
        m = sc.material(Material(tuple(world.landmark_color[i]), "plain"))
        inst = sc.instance(f"landmark:{int(lid)}")
        cx, cy = world.landmarks.xy[i]
        r, hgt = world.landmark_radius[i], world.landmark_height[i]
        ring = np.stack([cx + r * np.cos(th), cy + r * np.sin(th)], 1)
        for k in range(n_side):
            a, b2 = ring[k], ring[k + 1]
            sc.add_quad(
                np.array(
                    [[a[0], a[1], 0], [b2[0], b2[1], 0], [b2[0], b2[1], hgt], [a[0], a[1], hgt]]
                ),
                [[k * r, 0], [(k + 1) * r, 0], [(k + 1) * r, hgt], [k * r, hgt]],
                m,
                inst,
            )
        top = np.concatenate([[[cx, cy, hgt]], np.c_[ring[:-1], np.full(n_side, hgt)]])
        faces = [[0, 1 + k, 1 + (k + 1) % n_side] for k in range(n_side)]
        sc.add(top, faces, top[:, :2], m, inst)
    for i, t in enumerate(world.targets):
        mat = (
            Material(tuple(t.surface.color), t.surface.texture, t.surface.scale, t.board, t.square)
            if t.board
            else Material(tuple(t.surface.color), t.surface.texture, t.surface.scale)
        )
        m = sc.material(mat)
        loc = t.corners_local()
        sc.add_quad(t.world_T_target.act(loc), loc[:, :2], m, sc.instance(f"{t.kind}:{i}"))
        if t.windows:
            ws = t.window_surface
            wm = sc.material(
                Material((40.0, 55.0, 75.0), "plain")
                if ws is None
                else Material(tuple(ws.color), ws.texture, ws.scale)
            )
            for j, win in enumerate(t.windows):
                hw = win.size / 2
                c = (
                    np.array([[-hw[0], -hw[1]], [hw[0], -hw[1]], [hw[0], hw[1]], [-hw[0], hw[1]]])
                    + win.center
                )
                sc.add_quad(
                    t.world_T_target.act(np.c_[c, np.full(4, 0.005)]),
                    c,
                    wm,
                    sc.instance(f"window:{i}:{j}"),
                )
        xs.extend(t.world_T_target.act(loc)[:, :2])
    for b in world.boxes:
        xs.extend(b.footprint())
    pts = np.array(xs) if xs else np.zeros((1, 2))
    lo, hi = pts.min(0), pts.max(0)
    if floor_extent is not None or not world.walls:
        e = floor_extent or 60.0
        mid = (lo + hi) / 2
        lo, hi = mid - e, mid + e
    fq = np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]])
    sc.add_quad(
        fq,
        fq[:, :2],
        sc.material(Material(tuple(world.floor.color), world.floor.texture, world.floor.scale)),
        sc.instance("floor"),
    )
    cq = fq.copy()
    cq[:, 2] = world.ceiling_height
    sc.add_quad(
        cq[::-1],
        cq[::-1, :2],
        sc.material(
            Material(tuple(world.ceiling.color), world.ceiling.texture, world.ceiling.scale)
        ),
        sc.instance("ceiling"),
    )
    return sc


@dataclass(frozen=True)
class RenderResult:
    image: np.ndarray  # (H, W, 3) uint8 BGR
    depth: np.ndarray  # (H, W) z in the camera frame, m (inf where nothing)
    instance: np.ndarray  # (H, W) int32, 0 where nothing
    labels: dict[int, str]

    def mask(self, instance_id: int) -> np.ndarray:
        return self.instance == instance_id


def _clip_near(
    pc: np.ndarray, faces: np.ndarray, uv: np.ndarray, near: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Clip triangles (camera frame) at ``z = near``; returns per-triangle vertex arrays
    ``(T, 3, 3)``, ``(T, 3, 2)`` and the source face index ``(T,)``."""
    tri = pc[faces]
    tuv = uv[faces]
    inside = tri[:, :, 2] >= near
    n_in = inside.sum(1)
    keep = n_in == 3
    out_v, out_uv, out_f = [tri[keep]], [tuv[keep]], [np.flatnonzero(keep)]
    for f in np.flatnonzero((n_in > 0) & (n_in < 3)):
        poly, puv = [], []
        for k in range(3):
            a, b = tri[f, k], tri[f, (k + 1) % 3]
            ua, ub = tuv[f, k], tuv[f, (k + 1) % 3]
            ia, ib = a[2] >= near, b[2] >= near
            if ia:
                poly.append(a)
                puv.append(ua)
            if ia != ib:
                s = (near - a[2]) / (b[2] - a[2])
                poly.append(a + s * (b - a))
                puv.append(ua + s * (ub - ua))
        for k in range(1, len(poly) - 1):
            out_v.append(np.array([[poly[0], poly[k], poly[k + 1]]]))
            out_uv.append(np.array([[puv[0], puv[k], puv[k + 1]]]))
            out_f.append(np.array([f]))
    return np.concatenate(out_v), np.concatenate(out_uv), np.concatenate(out_f), tri


def rasterise_numpy(
    tri: np.ndarray, tuv: np.ndarray, src: np.ndarray, canvas: tuple
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Z-buffer rasterisation of camera-frame triangles ``(T, 3, 3)`` on the ideal canvas.

    Returns per canvas pixel: depth z (inf where empty), source face (-1), and the
    perspective-correct surface coordinates u, v. Pixel centres are inside when all barycentric
    weights are >= 0.
    """
    fx, fy, cx, cy, u0, v0, s, cw, ch = canvas
    z = tri[:, :, 2]
    px = ((fx * tri[:, :, 0] / z + cx) - u0 + 0.5) * s - 0.5
    py = ((fy * tri[:, :, 1] / z + cy) - v0 + 0.5) * s - 0.5
    zbuf = np.full((ch, cw), np.inf)
    fbuf = np.full((ch, cw), -1, dtype=np.int64)
    ubuf = np.zeros((ch, cw))
    vbuf = np.zeros((ch, cw))
    iz = 1.0 / z
    uz = tuv[:, :, 0] * iz
    vz = tuv[:, :, 1] * iz
    xmin = np.clip(np.floor(px.min(1)), 0, cw).astype(np.int64)
    xmax = np.clip(np.ceil(px.max(1)) + 1, 0, cw).astype(np.int64)
    ymin = np.clip(np.floor(py.min(1)), 0, ch).astype(np.int64)
    ymax = np.clip(np.ceil(py.max(1)) + 1, 0, ch).astype(np.int64)
    area = (px[:, 1] - px[:, 0]) * (py[:, 2] - py[:, 0]) - (px[:, 2] - px[:, 0]) * (
        py[:, 1] - py[:, 0]
    )
    for t in np.flatnonzero((xmax > xmin) & (ymax > ymin) & (np.abs(area) > 1e-12)):
        xs = np.arange(xmin[t], xmax[t], dtype=np.float64)
        ys = np.arange(ymin[t], ymax[t], dtype=np.float64)[:, None]
        ax, bx, cx_ = px[t]
        ay, by, cy_ = py[t]
        w0 = ((bx - xs) * (cy_ - ys) - (cx_ - xs) * (by - ys)) / area[t]
        w1 = ((cx_ - xs) * (ay - ys) - (ax - xs) * (cy_ - ys)) / area[t]
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        if not inside.any():
            continue
        izp = w0 * iz[t, 0] + w1 * iz[t, 1] + w2 * iz[t, 2]
        zp = 1.0 / izp
        sl = (slice(ymin[t], ymax[t]), slice(xmin[t], xmax[t]))
        closer = inside & (zp < zbuf[sl])
        if not closer.any():
            continue
        zbuf[sl][closer] = zp[closer]
        fbuf[sl][closer] = src[t]
        ubuf[sl][closer] = ((w0 * uz[t, 0] + w1 * uz[t, 1] + w2 * uz[t, 2]) * zp)[closer]
        vbuf[sl][closer] = ((w0 * vz[t, 0] + w1 * vz[t, 1] + w2 * vz[t, 2]) * zp)[closer]

    return zbuf, fbuf, ubuf, vbuf


def _material_table(materials: list[Material]) -> np.ndarray:
    """``(n_mat, 2, 4)``: (r, g, b, texture code), (scale, board cols, rows, square)."""
    out = np.zeros((max(len(materials), 1), 2, 4))
    for i, m in enumerate(materials):
        if not m.board and m.texture not in TEXTURE_CODES:
            raise ValueError(f"unknown texture {m.texture!r}")
        out[i, 0] = (*m.color, TEXTURE_CODES.get(m.texture, 0))
        cols, rows = m.board if m.board else (0, 0)
        out[i, 1] = (m.scale, cols, rows, m.square)
    return out


def _shade_numpy(
    scene: Scene,
    zbuf: np.ndarray,
    fbuf: np.ndarray,
    ubuf: np.ndarray,
    vbuf: np.ndarray,
    FM: np.ndarray,
    lambert_face: np.ndarray,
    canvas: tuple,
    world_T_camera: SE3,
) -> np.ndarray:
    """Colour ``(ch, cw, 3)`` float32 of the rasterised canvas: material x texture x Lambert x
    light level x distance shading (the oracle of the GLSL scene pass)."""
    fx, fy, cx, cy, u0, v0, s, cw, ch = canvas
    col = np.zeros((ch, cw, 3), dtype=np.float32)
    hit = fbuf >= 0
    fid = fbuf[hit]
    mat = FM[fid]
    u, v = ubuf[hit], vbuf[hit]
    bright = np.ones(len(fid))
    for mi in np.flatnonzero(np.bincount(mat, minlength=len(scene.materials))):
        m = scene.materials[int(mi)]
        sel = mat == mi
        bright[sel] = (
            checker(u[sel], v[sel], m.board, m.square)
            if m.board
            else texture(m.texture, u[sel], v[sel], m.scale)
        )
    zz = zbuf[hit]
    level = np.full(len(fid), scene.world.ambient if scene.world is not None else 1.0)
    if scene.world is not None and scene.world.lights:  # ambient-only worlds need no positions
        rr, cc = np.nonzero(hit)
        ui = (cc + 0.5) / s - 0.5 + u0
        vi = (rr + 0.5) / s - 0.5 + v0
        pcam = np.stack([(ui - cx) / fx * zz, (vi - cy) / fy * zz, zz], 1)
        # lit from the camera's side: a wall on a region boundary takes the light of the room
        # the camera is in, not a coin flip of round-off
        pcam *= (1.0 - _LIGHT_NUDGE / np.linalg.norm(pcam, axis=1))[:, None]
        pw = world_T_camera.act(pcam)
        level = scene.world.light_level(pw[:, :2])
    colors = np.array([m.color for m in scene.materials])
    col[hit] = colors[mat] * (bright * lambert_face[fid] * level * shade(zz))[:, None]
    return col


def gl_available() -> bool:
    """True when the moderngl backend can create a headless (EGL) context."""
    from robopercept.core.extras import available

    if not available("moderngl"):
        return False
    from robopercept.sim.render_gl import context

    return context() is not None


_WARP_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}


def _warp_key(camera: PinholeCamera, s: int, u0: float, v0: float) -> tuple:
    return (tuple(camera.K.ravel()), tuple(camera.dist), camera.size, s, u0, v0)


def _warp_tables(
    camera: PinholeCamera, s: int, u0: float, v0: float, cw: int, ch: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Remap tables from the distorted (supersampled) output to the ideal canvas, and the
    nearest canvas pixel of each output pixel centre; cached per camera and canvas."""
    key = _warp_key(camera, s, u0, v0)
    if key in _WARP_CACHE:
        return _WARP_CACHE[key]
    W, H = camera.size
    ou, ov = np.meshgrid((np.arange(W * s) + 0.5) / s - 0.5, (np.arange(H * s) + 0.5) / s - 0.5)
    ideal, _ = camera.undistort_points(np.stack([ou.ravel(), ov.ravel()], 1))
    mx = (((ideal[:, 0] - u0) + 0.5) * s - 0.5).reshape(H * s, W * s).astype(np.float32)
    my = (((ideal[:, 1] - v0) + 0.5) * s - 0.5).reshape(H * s, W * s).astype(np.float32)
    pu, pv = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    ideal1, _ = camera.undistort_points(np.stack([pu.ravel(), pv.ravel()], 1))
    ix = np.clip(np.rint(((ideal1[:, 0] - u0) + 0.5) * s - 0.5).astype(np.int64), 0, cw - 1)
    iy = np.clip(np.rint(((ideal1[:, 1] - v0) + 0.5) * s - 0.5).astype(np.int64), 0, ch - 1)
    if len(_WARP_CACHE) > 8:
        _WARP_CACHE.clear()
    _WARP_CACHE[key] = (mx, my, ix, iy)
    return mx, my, ix, iy


def render(
    scene: Scene,
    camera: PinholeCamera,
    world_T_camera: SE3,
    supersample: int = 2,
    near: float = 0.02,
    noise_std: float = 0.0,
    rng: np.random.Generator | None = None,
    backend: str = "auto",
) -> RenderResult:
    """Render ``scene`` seen by ``camera`` at ``world_T_camera`` (camera optical frame: x right,
    y down, z forward). ``backend``: ``"numpy"``, ``"moderngl"`` (the ``[render]`` extra, EGL) or
    ``"auto"`` (moderngl when it can create a context, else numpy); both rasterise the same
    canvas and share the shading and lens warp."""
    import cv2

    V, F, UV, FM, FI = scene.arrays()
    W, H = camera.size
    s = int(supersample)
    if s < 1:
        raise InvalidInputError(f"supersample: expected >= 1, got {supersample}")
    cam_T_world = world_T_camera.inverse()
    pc = cam_T_world.act(V)
    tri, tuv, src, _ = _clip_near(pc, F, UV, near)

    # ideal canvas covering the distorted image
    K = camera.K
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if camera.has_distortion:
        bu = np.linspace(-0.5, W - 0.5, 64)
        bv = np.linspace(-0.5, H - 0.5, 48)
        border = np.concatenate(
            [
                np.c_[bu, np.full_like(bu, -0.5)],
                np.c_[bu, np.full_like(bu, H - 0.5)],
                np.c_[np.full_like(bv, -0.5), bv],
                np.c_[np.full_like(bv, W - 0.5), bv],
            ]
        )
        ideal, _ = camera.undistort_points(border)
        u0, v0 = np.floor(ideal.min(0)) - 2
        u1, v1 = np.ceil(ideal.max(0)) + 2
    else:
        u0, v0, u1, v1 = 0.0, 0.0, float(W - 1), float(H - 1)
    cw, ch = int((u1 - u0 + 1) * s), int((v1 - v0 + 1) * s)
    # vertex positions on the canvas: canvas x = (u_ideal - u0 + 0.5) s - 0.5
    canvas = (fx, fy, cx, cy, float(u0), float(v0), s, cw, ch)
    if backend not in ("auto", "numpy", "moderngl"):
        raise InvalidInputError(f"backend: expected 'auto', 'numpy' or 'moderngl', got {backend!r}")
    use_gl = backend == "moderngl" or (backend == "auto" and gl_available())
    lambert_face = scene.lambert()
    world = scene.world
    ambient = world.ambient if world is not None else 1.0
    mx, my, ix, iy = _warp_tables(camera, s, float(u0), float(v0), cw, ch)
    if use_gl:
        from robopercept.sim.render_gl import render_gl

        lights = world.lights if world is not None else []
        img, depth, instance = render_gl(
            tri,
            tuv,
            world_T_camera.act(tri.reshape(-1, 3))[:, :2].reshape(-1, 3, 2),
            np.stack([FI[src], FM[src], lambert_face[src]], 1),
            _material_table(scene.materials),
            np.array([[list(lt.region), [lt.level, 0, 0, 0]] for lt in lights]).reshape(-1, 2, 4),
            ambient,
            world_T_camera.translation[:2],
            _LIGHT_NUDGE,
            canvas,
            (mx, my, ix, iy, W, H),
            _warp_key(camera, s, float(u0), float(v0)),
            near,
            quantise=noise_std <= 0,
        )
        depth = depth.astype(np.float64)
    else:
        zbuf, fbuf, ubuf, vbuf = rasterise_numpy(tri, tuv, src, canvas)
        img = _shade_numpy(scene, zbuf, fbuf, ubuf, vbuf, FM, lambert_face, canvas, world_T_camera)
        # warp to the distorted image and area-average the supersamples
        img = cv2.remap(
            img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )
        if s > 1:
            img = cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA)
        # ids and depth: nearest canvas sample at each output pixel centre
        f1 = fbuf[iy, ix]
        depth = zbuf[iy, ix].reshape(H, W)
        instance = np.where(f1 >= 0, FI[np.maximum(f1, 0)], 0).reshape(H, W).astype(np.int32)
    if img.dtype == np.uint8:  # quantised on the GPU
        return RenderResult(img, depth, instance, dict(scene.labels))
    # in place on one float64 copy, channels swapped on the uint8 result: the same pixels as
    # clip(rint(img + noise)) in RGB order reversed, in 4 of the 11 ms (320 x 240, with noise)
    img = img.astype(np.float64)
    if noise_std > 0:
        img += (rng if rng is not None else np.random.default_rng(0)).normal(
            0.0, noise_std, img.shape
        )
    np.rint(img, out=img)
    np.clip(img, 0, 255, out=img)
    image = cv2.cvtColor(img.astype(np.uint8), cv2.COLOR_RGB2BGR)
    return RenderResult(image, depth, instance, dict(scene.labels))
