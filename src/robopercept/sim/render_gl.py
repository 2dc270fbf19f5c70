"""moderngl (OpenGL 3.3 via EGL, e.g. Mesa llvmpipe) backend of :mod:`robopercept.sim.render`.

Everything after the near-plane clip runs in two shader passes:

1. the scene pass rasterises the camera-frame triangles on the ideal canvas (the numpy
   rasteriser's pixel-centre convention) and shades each fragment as the numpy path does:
   material colour x procedural texture (:mod:`robopercept.sim.textures`, the same 32-bit integer
   hash) x Lambert term x light level of the fragment's world position x distance shading;
2. the lens pass applies the exact lens warp per output supersample (bilinear with a zero
   border, as ``cv2.remap`` does with float maps), area-averages the
   supersamples, and fetches depth and face id at the nearest canvas sample.

Only the ``(H, W)`` result is read back. The numpy backend is the oracle the tests hold this
one to (masks, depth, colour).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np

from robopercept.core.extras import require

__all__ = ["context", "render_gl"]

_SCENE_VS = """
uniform vec2 px;  // clip X = px.x * x + px.y * z
uniform vec2 py;  // clip Y = py.x * y + py.y * z
uniform vec2 nf;  // near, far
in vec3 in_pos;
in vec2 in_uv;
in vec2 in_wxy;
in vec3 in_attr;  // instance, material, Lambert factor
in vec4 in_plane;  // the triangle's plane in the camera frame: n . p = d
invariant gl_Position;  // the depth pre-pass and the shading draws must agree exactly
out vec2 v_uv;
out vec2 v_wxy;
out vec3 v_pc;
out float v_z;
flat out vec3 v_attr;
flat out vec4 v_plane;
void main() {
    float z = in_pos.z;
    float n = nf.x, f = nf.y;
    gl_Position = vec4(px.x * in_pos.x + px.y * z, py.x * in_pos.y + py.y * z,
                       (z * (f + n) - 2.0 * f * n) / (f - n), z);
    v_uv = in_uv;
    v_wxy = in_wxy;
    v_pc = in_pos;
    v_z = z;
    v_attr = in_attr;
    v_plane = in_plane;
}
"""

_SCENE_FS = """
uniform sampler2D mats;    // (n_mat, 2): (r, g, b, texture code), (scale, cols, rows, square)
uniform sampler2D lights;  // (n_lights, 2): (x0, y0, x1, y1), (level, 0, 0, 0)
uniform int n_lights;
uniform float ambient;
uniform vec2 cam_xy;  // camera position, world x, y
uniform float nudge;  // m towards the camera where the light level is looked up
in vec2 v_uv;
in vec2 v_wxy;
in vec3 v_pc;
in float v_z;
flat in vec3 v_attr;
flat in vec4 v_plane;
uniform vec4 ray;  // pixel ray x = ray.x * frag x + ray.y, y = ray.z * frag y + ray.w
layout(location = 0) out vec4 f_col;
layout(location = 1) out float f_face;

float hash(float x, float y, uint salt) {
    uint h = uint(int(x)) * 374761393u + uint(int(y)) * 668265263u + salt * 2147483647u;
    h = (h ^ (h >> 13u)) * 1274126177u;
    h = h ^ (h >> 16u);
    return float(h & 16777215u) / 16777216.0;
}

float vnoise(vec2 p, uint salt) {
    vec2 i = floor(p);
    vec2 f = p - i;
    f = f * f * (3.0 - 2.0 * f);
    float a = hash(i.x, i.y, salt), b = hash(i.x + 1.0, i.y, salt);
    float c = hash(i.x, i.y + 1.0, salt), d = hash(i.x + 1.0, i.y + 1.0, salt);
    return (a * (1.0 - f.x) + b * f.x) * (1.0 - f.y) + (c * (1.0 - f.x) + d * f.x) * f.y;
}

// one program per texture (TEX = robopercept.sim.textures.TEXTURE_CODES, 8 = chessboard):
// llvmpipe runs every branch of an if under a mask, so a run-time switch costs all of them
float brightness(float u, float v, vec4 m1) {
    float scale = m1.x;
#if TEX == 1
    return 0.9 + 0.12 * vnoise(vec2(u, v) / 0.15, 1u);
#elif TEX == 2
    return 0.78 + 0.14 * vnoise(vec2(u, v) / 0.4, 2u) + 0.1 * vnoise(vec2(u, v) / 0.05, 3u);
#elif TEX == 3
    return 0.8 + 0.2 * vnoise(vec2(u, v) / 0.03, 4u);
#elif TEX == 4
    float g = sin(6.283185307179586 * (v / (scale * 0.08)
                  + 0.8 * vnoise(vec2(u / (scale * 2.0), v / scale), 5u)));
    return 0.88 + 0.12 * g;
#elif TEX == 5
    float fu = mod(u / scale, 1.0), fv = mod(v / scale, 1.0);
    bool grout = min(fu, 1.0 - fu) < 0.02 / scale || min(fv, 1.0 - fv) < 0.02 / scale;
    return grout ? 0.6 : 0.9 + 0.15 * hash(floor(u / scale), floor(v / scale), 6u);
#elif TEX == 6
    float hb = scale / 3.0;
    float row = floor(v / hb);
    float uu = u / scale + 0.5 * mod(row, 2.0);
    float fu = mod(uu, 1.0), fv = mod(v / hb, 1.0);
    return (fu < 0.04 || fv < 0.1) ? 1.25 : 0.8 + 0.25 * hash(floor(uu), row, 7u);
#elif TEX == 7
    float on = sin(u * 9.0) * cos(v * 7.0) > 0.0 ? 1.0 : 0.0;
    return 0.55 + 0.35 * on + 0.2 * vnoise(vec2(u, v) / 0.05, 8u);
#elif TEX == 8
    float cols = m1.y, rows = m1.z, sq = m1.w;
    float i = floor(u / sq + (cols + 1.0) / 2.0);
    float j = floor((rows + 1.0) / 2.0 - v / sq);
    bool inside = i >= 0.0 && i <= cols && j >= 0.0 && j <= rows;
    return (inside && mod(i + j, 2.0) == 0.0) ? 0.15 : 1.0;
#else
    return 1.0;
#endif
}

void main() {
    int m = int(v_attr.y);
    vec4 m0 = texelFetch(mats, ivec2(m, 0), 0);
    vec4 m1 = texelFetch(mats, ivec2(m, 1), 0);
    float bright = brightness(v_uv.x, v_uv.y, m1);
    float level = ambient;
    vec2 w = v_wxy + (cam_xy - v_wxy) * (nudge / length(v_pc));
    for (int k = 0; k < n_lights; ++k) {
        vec4 r = texelFetch(lights, ivec2(k, 0), 0);
        if (w.x >= r.x && w.x <= r.z && w.y >= r.y && w.y <= r.w) {
            level = texelFetch(lights, ivec2(k, 1), 0).x;
            break;
        }
    }
    // depth from the pixel-centre ray and the plane: exact to float32, unlike the interpolated
    // v_z (the rasteriser snaps vertices to 1/256 px); edge-on triangles keep v_z
    vec3 dir = vec3(ray.x * gl_FragCoord.x + ray.y, ray.z * gl_FragCoord.y + ray.w, 1.0);
    float z = v_plane.w / dot(v_plane.xyz, dir);
    z = abs(z - v_z) < 0.01 * v_z ? z : v_z;
    float k = bright * v_attr.z * level / (1.0 + 0.08 * z);
    f_col = vec4(m0.rgb * k, z);
    f_face = v_attr.x + 1.0;
}
"""

_DEPTH_FS = """
#version 330
void main() {}
"""

# the pixels no triangle covered: drawn last at the far plane (depth test <=) instead of
# clearing the colour attachments, which costs llvmpipe 4x more than this
_BACKGROUND_VS = """
#version 330
void main() {
    vec2 p = vec2(float((gl_VertexID & 1) * 4 - 1), float((gl_VertexID & 2) * 2 - 1));
    gl_Position = vec4(p, 1.0, 1.0);
}
"""

_BACKGROUND_FS = """
#version 330
layout(location = 0) out vec4 f_col;
layout(location = 1) out float f_face;
void main() {
    f_col = vec4(0.0);
    f_face = 0.0;
}
"""

_LENS_VS = """
void main() {
    vec2 p = vec2(float((gl_VertexID & 1) * 4 - 1), float((gl_VertexID & 2) * 2 - 1));
    gl_Position = vec4(p, 0.0, 1.0);
}
"""

_LENS_FS = """
uniform sampler2D col;    // canvas: (r, g, b, z)
uniform sampler2D inst;   // canvas: instance id + 1 (0 = nothing)
// (W T, H), T texels per output pixel: canvas x, y of its s x s supersamples (row-major),
// then of the canvas sample nearest to its centre, packed four floats per texel
uniform sampler2D warp;
const int s = SUPERSAMPLE;  // compile-time, so that the loops unroll
const int T = (2 * s * s + 2 + 3) / 4;

vec2 coord(int px, int py, int k) {
    vec4 t = texelFetch(warp, ivec2(px * T + k / 2, py), 0);
    return (k % 2 == 0) ? t.xy : t.zw;
}
layout(location = 0) out vec2 o_zi;   // depth, instance + 1
layout(location = 1) out vec4 o_col;  // QUANT: BGR / 255 rounded as np.rint, else RGB

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec2 inv = 1.0 / vec2(textureSize(col, 0));
    vec3 acc = vec3(0.0);
    for (int b = 0; b < s; ++b) {
        for (int a = 0; a < s; ++a) {
            vec2 m = coord(p.x, p.y, b * s + a);
            acc += texture(col, (m + 0.5) * inv).rgb;  // bilinear, zero border
        }
    }
    acc /= float(s * s);
    ivec2 q = ivec2(coord(p.x, p.y, s * s));
    o_zi = vec2(texelFetch(col, q, 0).a, texelFetch(inst, q, 0).r);
#ifdef QUANT
    o_col = vec4(clamp(roundEven(acc.bgr), 0.0, 255.0) / 255.0, 1.0);
#else
    o_col = vec4(acc, 1.0);
#endif
}
"""

_STATE: dict[str, Any] = {}
# vertex buffer layout (attribute, floats); a program may not use them all (plain: no uv)
_LAYOUT = (("in_pos", 3), ("in_uv", 2), ("in_wxy", 2), ("in_attr", 3), ("in_plane", 4))


def context() -> Any | None:
    """The process-wide headless context, or None when EGL/OpenGL 3.3 is unavailable."""
    if "ctx" not in _STATE:
        try:
            moderngl = require("moderngl", "render", "the moderngl renderer")
            ctx = moderngl.create_context(standalone=True, backend="egl")
            bg = ctx.program(vertex_shader=_BACKGROUND_VS, fragment_shader=_BACKGROUND_FS)
            _STATE.update(ctx=ctx, scene={}, lens={}, error="", background=ctx.vertex_array(bg, []))
            bilinear = ctx.sampler(
                filter=(moderngl.LINEAR, moderngl.LINEAR),
                repeat_x=False,
                repeat_y=False,
                border_color=(0.0, 0.0, 0.0, 0.0),
            )
            _STATE.update(fbo=OrderedDict(), warp=OrderedDict(), bilinear=bilinear)
        except Exception as exc:  # no EGL display, old GL, missing driver: fall back to numpy
            _STATE.update(ctx=None, error=f"{type(exc).__name__}: {exc}")
    return _STATE["ctx"]


def _scene_program(ctx: Any, code: int) -> Any:
    """The scene pass compiled for one texture code (8: chessboard; -1: depth only)."""
    progs = _STATE["scene"]
    if code not in progs:
        head = f"#version 330\n#define TEX {int(code)}\n"
        if code < 0:
            prog = ctx.program(vertex_shader=head + _SCENE_VS, fragment_shader=_DEPTH_FS)
        else:
            prog = ctx.program(vertex_shader=head + _SCENE_VS, fragment_shader=head + _SCENE_FS)
            for name, unit in (("mats", 0), ("lights", 1)):
                prog[name].value = unit
        progs[code] = prog
    return progs[code]


def _lens_program(ctx: Any, s: int, quant: bool) -> tuple:
    """The lens pass (program, vertex array) for supersampling ``s``, quantised or float."""
    key = (int(s), bool(quant))
    if key not in _STATE["lens"]:
        head = f"#version 330\n#define SUPERSAMPLE {int(s)}\n" + (
            "#define QUANT\n" if quant else ""
        )
        prog = ctx.program(vertex_shader=head + _LENS_VS, fragment_shader=head + _LENS_FS)
        for name, unit in (("col", 0), ("inst", 1), ("warp", 2)):
            prog[name].value = unit
        _STATE["lens"][key] = (prog, ctx.vertex_array(prog, []))
    return _STATE["lens"][key]


def _draw(
    ctx: Any, prog: Any, vbo: Any, uniforms: dict, a: int, b: int, fbo: Any, ibo: Any = None
) -> None:
    """Draw triangles ``a:b`` of ``vbo`` (or of the index buffer ``ibo``) with ``prog`` into ``fbo``."""
    import moderngl

    for name, value in uniforms.items():
        if name in prog:
            prog[name].value = value
    used = [name for name, _ in _LAYOUT if name in prog]
    fmt = " ".join(f"{k}f" if name in prog else f"{4 * k}x" for name, k in _LAYOUT)
    vao = ctx.vertex_array(prog, [(vbo, fmt, *used)], index_buffer=ibo, index_element_size=4)
    fbo.use()
    vao.render(moderngl.TRIANGLES, vertices=3 * (b - a), first=3 * a)
    vao.release()


def _cached(cache: OrderedDict, key: tuple, keep: int, make: Callable[[], tuple]) -> tuple:
    """``cache[key]``, made on a miss.

    Least recently used entries beyond ``keep`` are released: never the one returned, nor
    one handed out moments before in the same render (``keep`` >= 2).
    """
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    cache[key] = make()
    while len(cache) > keep:
        _, old = cache.popitem(last=False)
        for obj in old:
            obj.release()
    return cache[key]


def _framebuffer(ctx: Any, w: int, h: int, kind: str) -> tuple:
    """Framebuffer of a kind, cached by size.

    ``"scene"``: RGBA32F colour + z and R32F instance, with depth; ``"float"`` / ``"quant"``
    (the lens pass): RG32F z + instance and RGBA32F / RGBA8 colour.
    """

    def make() -> tuple:
        if kind == "scene":
            att = [ctx.texture((w, h), 4, dtype="f4"), ctx.texture((w, h), 1, dtype="f4")]
            depth = ctx.depth_renderbuffer((w, h))
            fbo = ctx.framebuffer(color_attachments=att, depth_attachment=depth)
            only_depth = ctx.framebuffer(depth_attachment=depth)
            return (fbo, *att, only_depth, depth)
        att = [
            ctx.texture((w, h), 2, dtype="f4"),
            ctx.texture((w, h), 4, dtype="f4" if kind == "float" else "f1"),
        ]
        return (ctx.framebuffer(color_attachments=att), *att)

    return _cached(_STATE["fbo"], (w, h, kind), 6, make)


def _table(ctx: Any, a: np.ndarray) -> Any:
    """RGBA32F texture from ``(rows, cols, 4)`` data (texel (x, y) = ``a[y, x]``)."""
    a = np.ascontiguousarray(a, dtype="f4")
    t = ctx.texture((a.shape[1], a.shape[0]), a.shape[2], a.tobytes(), dtype="f4")
    return t


def _warp_texture(ctx: Any, key: tuple, warp: tuple) -> Any:
    """The lens pass's coordinate texture (see ``_LENS_FS``), cached per camera and canvas."""

    def make() -> tuple:
        mx, my, ix, iy, W, H = warp
        s = mx.shape[1] // W
        # (H, s, W, s) -> (H, W, s, s): output pixel, then its supersamples row by row
        sub = np.stack([mx, my], -1).reshape(H, s, W, s, 2).transpose(0, 2, 1, 3, 4)
        per = np.concatenate(
            [sub.reshape(H, W, 2 * s * s), np.stack([ix, iy], -1).reshape(H, W, 2)], axis=2
        )
        n_tex = (2 * s * s + 2 + 3) // 4
        per = np.pad(per, ((0, 0), (0, 0), (0, 4 * n_tex - per.shape[2])))
        data = per.reshape(H, W * n_tex, 4).astype("f4")
        return (ctx.texture((W * n_tex, H), 4, data.tobytes(), dtype="f4"),)

    return _cached(_STATE["warp"], key, 8, make)[0]


def render_gl(
    tri: np.ndarray,
    tuv: np.ndarray,
    twxy: np.ndarray,
    attr: np.ndarray,
    materials: np.ndarray,
    lights: np.ndarray,
    ambient: float,
    cam_xy: np.ndarray,
    light_nudge: float,
    canvas: tuple,
    warp: tuple,
    warp_key: tuple,
    near: float,
    quantise: bool,
    far: float = 2000.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shade, lens-warp and area-average on the GPU.

    Parameters
    ----------
    tri, tuv, twxy : ndarray
        Clipped triangles: camera-frame vertices ``(T, 3, 3)`` m, surface coordinates
        ``(T, 3, 2)`` m and world x, y ``(T, 3, 2)`` m.
    attr : ndarray
        Per triangle ``(T, 3)``: instance id (0 for unlabelled surfaces), material index,
        Lambert factor.
    materials : ndarray
        ``(n_mat, 2, 4)``: (r, g, b, texture code), (scale, board cols, rows, square).
    lights : ndarray
        ``(n_lights, 2, 4)``: region (x0, y0, x1, y1), (level, 0, 0, 0); the first match wins.
    ambient : float
        Light level outside every region.
    cam_xy, light_nudge : ndarray, float
        The camera's world x, y, m, and how far towards it (m) light levels are looked up (as
        the numpy shading does).
    canvas, warp, warp_key : tuple
        The ideal canvas of :func:`robopercept.sim.render.render`, its lens tables
        ``(mx, my, ix, iy, W, H)`` and their cache key.
    near, far : float
        Clip distances, m.
    quantise : bool
        Return the final uint8 BGR image (rounded half to even, clipped) instead of float RGB
        (for noise to be added first).

    Returns
    -------
    image : ndarray
        ``(H, W, 3)`` uint8 BGR, or float32 RGB before noise and quantisation.
    depth : ndarray
        ``(H, W)`` float32 camera z, m (inf where nothing).
    instance : ndarray
        ``(H, W)`` int32 instance id (0 where nothing).
    """
    ctx = context()
    if ctx is None:
        from robopercept.core.errors import MissingExtraError

        raise MissingExtraError(
            "moderngl", "render", f"the moderngl renderer ({_STATE.get('error', '')})"
        )
    import moderngl

    fx, fy, cx, cy, u0, v0, s, cw, ch = canvas
    W, H = warp[4], warp[5]
    uniforms = {
        # canvas x = s (fx x / z + cx - u0 + 0.5) - 0.5; window x = canvas x + 0.5;
        # ndc = 2 win / cw - 1; framebuffer row r holds canvas row r (no flips: every
        # texture here is indexed by image rows)
        "px": (2.0 * s * fx / cw, 2.0 * s * (cx - u0 + 0.5) / cw - 1.0),
        "py": (2.0 * s * fy / ch, 2.0 * s * (cy - v0 + 0.5) / ch - 1.0),
        "nf": (float(near) * 0.5, float(far)),
        "n_lights": len(lights),
        "ambient": float(ambient),
        "cam_xy": (float(cam_xy[0]), float(cam_xy[1])),
        "nudge": float(light_nudge),
        # canvas x + 0.5 = frag x; u = frag x / s - 0.5 + u0; ray x = (u - cx) / fx
        "ray": (1.0 / (s * fx), (u0 - 0.5 - cx) / fx, 1.0 / (s * fy), (v0 - 0.5 - cy) / fy),
    }
    n = len(tri)
    # one draw per texture (see _SCENE_FS), each front to back so that the early depth test
    # skips shading hidden fragments; textures in the order of their nearest triangle
    zmin = tri[:, :, 2].min(1)
    mi = attr[:, 1].astype(np.int64)
    code = np.where(materials[mi, 1, 1] > 0, 8, materials[mi, 0, 3]).astype(np.int64)
    first = np.full(9, np.inf)
    np.minimum.at(first, code, zmin)
    order = np.lexsort((zmin, first[code]))
    t = tri[order]
    nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    plane = np.c_[nrm, np.einsum("ij,ij->i", nrm, t[:, 0])]
    data = np.concatenate(
        [
            t.reshape(-1, 3),
            tuv[order].reshape(-1, 2),
            twxy[order].reshape(-1, 2),
            np.repeat(attr[order], 3, axis=0),
            np.repeat(plane, 3, axis=0),
        ],
        axis=1,
    ).astype("f4")
    fbo, col, face, fbo_depth, _ = _framebuffer(ctx, cw, ch, "scene")
    fbo_depth.clear(depth=1.0)
    ctx.enable(moderngl.DEPTH_TEST)
    ctx.disable(moderngl.CULL_FACE)
    if n:  # everything may lie behind the near plane
        vbo = ctx.buffer(data.tobytes())
        mats = _table(ctx, np.transpose(materials, (1, 0, 2)))
        lt = _table(ctx, np.transpose(lights, (1, 0, 2)) if len(lights) else np.zeros((2, 1, 4)))
        mats.use(0)
        lt.use(1)
        # depth pre-pass (front to back), then each texture's draw shades only what is seen
        # (all triangles front to back through an index buffer)
        rank = np.argsort(zmin[order], kind="stable")
        ibo = ctx.buffer((3 * rank[:, None] + np.arange(3)).astype("i4").tobytes())
        _draw(ctx, _scene_program(ctx, -1), vbo, uniforms, 0, n, fbo_depth, ibo)
        ibo.release()
        ctx.depth_func = "<="
        sc = code[order]
        starts = np.flatnonzero(np.r_[True, sc[1:] != sc[:-1]])
        for a, b in zip(starts, np.r_[starts[1:], n], strict=True):
            _draw(ctx, _scene_program(ctx, int(sc[a])), vbo, uniforms, int(a), int(b), fbo)
        for obj in (vbo, mats, lt):
            obj.release()
    ctx.depth_func = "<="
    fbo.use()
    _STATE["background"].render(moderngl.TRIANGLES, vertices=3)
    ctx.depth_func = "<"

    wt = _warp_texture(ctx, warp_key, warp)
    out = _framebuffer(ctx, W, H, "quant" if quantise else "float")[0]
    out.use()
    ctx.disable(moderngl.DEPTH_TEST)
    lens_vao = _lens_program(ctx, s, quantise)[1]
    col.use(0)
    _STATE["bilinear"].use(0)
    face.use(1)
    wt.use(2)
    lens_vao.render(moderngl.TRIANGLES, vertices=3)
    zi = np.frombuffer(out.read(components=2, attachment=0, dtype="f4"), np.float32)
    zi = zi.reshape(H, W, 2)
    code = zi[..., 1].astype(np.int32)  # instance + 1, 0 = nothing (exact: ids < 2**24)
    hit = code > 0
    instance = np.maximum(code - 1, 0)  # 0 also for surfaces drawn as instance 0
    depth = np.where(hit, zi[..., 0], np.inf)
    if quantise:
        bgr = np.frombuffer(out.read(components=4, attachment=1, dtype="f1"), np.uint8)
        return bgr.reshape(H, W, 4)[..., :3].copy(), depth, instance
    rgb = np.frombuffer(out.read(components=4, attachment=1, dtype="f4"), np.float32)
    return rgb.reshape(H, W, 4)[..., :3], depth, instance
