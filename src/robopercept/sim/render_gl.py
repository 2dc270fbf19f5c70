"""moderngl (OpenGL 3.3 via EGL, e.g. Mesa llvmpipe) rasteriser for :mod:`robopercept.sim.render`.

It fills the same canvas buffers as the numpy rasteriser (face id, surface u, v and camera depth
per pixel, with the same pixel-centre convention), so shading, lens warp and instance masks are
shared and the two backends agree up to the fill rule on triangle edges.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robopercept.core.extras import require

__all__ = ["context", "rasterise_gl"]

_VS = """
#version 330
uniform vec2 px;  // clip X = px.x * x + px.y * z
uniform vec2 py;  // clip Y = py.x * y + py.y * z
uniform vec2 nf;  // near, far
in vec3 in_pos;
in vec2 in_uv;
in float in_face;
out vec2 v_uv;
out float v_z;
flat out float v_face;
void main() {
    float z = in_pos.z;
    float n = nf.x, f = nf.y;
    gl_Position = vec4(px.x * in_pos.x + px.y * z, py.x * in_pos.y + py.y * z, (z * (f + n) - 2.0 * f * n) / (f - n), z);
    v_uv = in_uv;
    v_z = z;
    v_face = in_face;
}
"""

_FS = """
#version 330
in vec2 v_uv;
in float v_z;
flat in float v_face;
out vec4 f_out;
void main() { f_out = vec4(v_face + 1.0, v_uv, v_z); }
"""

_STATE: dict[str, Any] = {}


def context() -> Any | None:
    """The process-wide headless context, or None when EGL/OpenGL 3.3 is unavailable."""
    if "ctx" not in _STATE:
        try:
            moderngl = require("moderngl", "render", "the moderngl renderer")
            ctx = moderngl.create_context(standalone=True, backend="egl")
            prog = ctx.program(vertex_shader=_VS, fragment_shader=_FS)
            _STATE.update(ctx=ctx, prog=prog, fbo={}, error="")
        except Exception as exc:  # no EGL display, old GL, missing driver: fall back to numpy
            _STATE.update(ctx=None, error=f"{type(exc).__name__}: {exc}")
    return _STATE["ctx"]


def _framebuffer(ctx: Any, cw: int, ch: int) -> Any:
    fbos = _STATE["fbo"]
    if (cw, ch) not in fbos:
        if len(fbos) > 4:
            for f in fbos.values():
                f.release()
            fbos.clear()
        fbos[(cw, ch)] = ctx.framebuffer(
            color_attachments=[ctx.texture((cw, ch), 4, dtype="f4")],
            depth_attachment=ctx.depth_renderbuffer((cw, ch)),
        )
    return fbos[(cw, ch)]


def rasterise_gl(
    tri: np.ndarray,
    tuv: np.ndarray,
    src: np.ndarray,
    canvas: tuple,
    near: float,
    far: float = 2000.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Same contract as :func:`robopercept.sim.render.rasterise_numpy`."""
    ctx = context()
    if ctx is None:
        from robopercept.core.errors import MissingExtraError

        raise MissingExtraError(
            "moderngl", "render", f"the moderngl renderer ({_STATE.get('error', '')})"
        )
    import moderngl

    fx, fy, cx, cy, u0, v0, s, cw, ch = canvas
    prog = _STATE["prog"]
    # canvas x = s (fx x / z + cx - u0 + 0.5) - 0.5; window x = canvas x + 0.5; ndc = 2 win / cw - 1
    prog["px"].value = (2.0 * s * fx / cw, 2.0 * s * (cx - u0 + 0.5) / cw - 1.0)
    # rows grow downwards: ndc y = 1 - 2 (canvas y + 0.5) / ch
    prog["py"].value = (-2.0 * s * fy / ch, 1.0 - 2.0 * s * (cy - v0 + 0.5) / ch)
    prog["nf"].value = (float(near) * 0.5, float(far))
    data = np.concatenate(
        [tri.reshape(-1, 3), tuv.reshape(-1, 2), np.repeat(src.astype(np.float64), 3)[:, None]],
        axis=1,
    ).astype("f4")
    vbo = ctx.buffer(data.tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "3f 2f 1f", "in_pos", "in_uv", "in_face")])
    fbo = _framebuffer(ctx, cw, ch)
    fbo.use()
    fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
    ctx.enable(moderngl.DEPTH_TEST)
    ctx.disable(moderngl.CULL_FACE)
    vao.render(moderngl.TRIANGLES)
    buf = np.frombuffer(fbo.read(components=4, dtype="f4"), dtype=np.float32).reshape(ch, cw, 4)[
        ::-1
    ]
    vao.release()
    vbo.release()
    face = np.rint(buf[..., 0]).astype(np.int64) - 1
    empty = face < 0
    z = np.where(empty, np.inf, buf[..., 3].astype(np.float64))
    return z, face, buf[..., 1].astype(np.float64), buf[..., 2].astype(np.float64)
