"""Offscreen OpenGL rendering of meshes (moderngl over EGL: headless, Mesa or GPU)."""

from __future__ import annotations

import numpy as np

from surfanim.data.geometry import vertex_normals
from surfanim.errors import RenderError
from surfanim.render.camera import look_at, perspective

_MESH_VS = """
#version 330
uniform mat4 mvp;
in vec3 in_pos; in vec3 in_normal; in vec3 in_color; in vec2 in_uv;
out vec3 v_normal; out vec3 v_color; out vec2 v_uv; out vec3 v_pos;
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    v_normal = in_normal; v_color = in_color; v_uv = in_uv; v_pos = in_pos;
}
"""
_MESH_FS = """
#version 330
uniform sampler2D tex; uniform bool use_texture; uniform vec3 eye;
in vec3 v_normal; in vec3 v_color; in vec2 v_uv; in vec3 v_pos;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    vec3 view = normalize(eye - v_pos);
    if (dot(n, view) < 0.0) n = -n;   // open meshes: light the inside too
    vec3 base = use_texture ? texture(tex, v_uv).rgb : v_color;
    vec3 key = normalize(vec3(0.45, 0.8, 0.35));
    vec3 fill = normalize(vec3(-0.6, 0.3, -0.4));
    float diffuse = 0.68 * max(dot(n, key), 0.0) + 0.22 * max(dot(n, fill), 0.0);
    float hemi = 0.30 + 0.12 * n.y;
    float rim = 0.12 * pow(1.0 - max(dot(n, view), 0.0), 3.0);
    vec3 h = normalize(key + view);
    float spec = 0.08 * pow(max(dot(n, h), 0.0), 32.0);
    f_color = vec4(base * (hemi + diffuse) + vec3(rim + spec), 1.0);
}
"""
_GROUND_VS = """
#version 330
uniform mat4 mvp; in vec3 in_pos; out vec3 v_pos;
void main() { gl_Position = mvp * vec4(in_pos, 1.0); v_pos = in_pos; }
"""
_GROUND_FS = """
#version 330
uniform vec3 shadow_centre; uniform float shadow_radius; uniform vec3 eye;
in vec3 v_pos; out vec4 f_color;
float grid(vec2 p, float spacing, float width) {
    vec2 q = p / spacing;
    vec2 d = abs(fract(q - 0.5) - 0.5) / fwidth(q);
    return 1.0 - clamp(min(d.x, d.y) - width, 0.0, 1.0);
}
void main() {
    vec2 p = v_pos.xz;
    vec3 c = vec3(0.80, 0.81, 0.82);
    c = mix(c, vec3(0.62, 0.64, 0.67), grid(p, 0.25, 0.0) * 0.5);
    c = mix(c, vec3(0.45, 0.47, 0.52), grid(p, 1.0, 0.6));
    float d = length(p - shadow_centre.xz) / shadow_radius;
    c *= 1.0 - 0.45 * exp(-2.5 * d * d);
    float fade = clamp(length(v_pos - eye) / 40.0, 0.0, 1.0);
    f_color = vec4(mix(c, vec3(0.93, 0.94, 0.96), fade), 1.0);
}
"""


class OffscreenRenderer:
    """Renders one mesh on a ground grid to an ``(H, W, 3) uint8`` image.

    The EGL context works without a display: on Mesa's software rasteriser (llvmpipe)
    where there is no GPU, on the GPU where there is one.
    """

    def __init__(self, width: int = 640, height: int = 480, *, samples: int = 4, fovy: float = 35.0):
        try:
            import moderngl
        except ImportError:
            raise RenderError("rendering needs the 'render' extra: pip install 'surfanim[render]'") from None
        if width < 16 or height < 16 or width > 8192 or height > 8192:
            raise RenderError(f"image size {width}x{height} is out of range (16..8192)")
        import os

        # Which EGL device: 0 is the first GPU where there is one, else Mesa's software
        # device; SURFANIM_EGL_DEVICE picks another on multi-GPU machines.
        device = int(os.environ.get("SURFANIM_EGL_DEVICE", "0"))
        try:
            self.ctx = moderngl.create_context(standalone=True, backend="egl", device_index=device)
        except Exception as exc:
            raise RenderError(
                f"cannot create a headless OpenGL context (EGL): {exc}. "
                "On Debian/Ubuntu install libegl1 libgl1-mesa-dri"
            ) from None
        self.width, self.height, self.fovy = width, height, fovy
        ctx = self.ctx
        max_samples = ctx.max_samples
        samples = min(samples, max_samples)
        self._msaa = ctx.framebuffer(
            color_attachments=[ctx.renderbuffer((width, height), samples=samples)],
            depth_attachment=ctx.depth_renderbuffer((width, height), samples=samples),
        )
        self._resolve = ctx.framebuffer(color_attachments=[ctx.renderbuffer((width, height))])
        self._mesh_prog = ctx.program(vertex_shader=_MESH_VS, fragment_shader=_MESH_FS)
        self._ground_prog = ctx.program(vertex_shader=_GROUND_VS, fragment_shader=_GROUND_FS)
        self._texture = None
        self._vbo = None
        self._capacity = 0
        size = 60.0
        quad = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, -1], [1, 0, 1], [-1, 0, 1]], np.float32) * size
        self._ground_vbo = ctx.buffer(quad.tobytes())
        self._ground_vao = ctx.vertex_array(self._ground_prog, [(self._ground_vbo, "3f", "in_pos")])
        self.renderer_name = ctx.info.get("GL_RENDERER", "unknown")

    def set_texture(self, image: np.ndarray | None) -> None:
        if self._texture is not None:
            self._texture.release()
            self._texture = None
        if image is not None:
            img = np.ascontiguousarray(image[::-1])  # image rows top-down; GL expects bottom-up
            tex = self.ctx.texture((img.shape[1], img.shape[0]), img.shape[2], img.tobytes())
            tex.build_mipmaps()
            import moderngl

            tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
            self._texture = tex

    def _upload(self, data: np.ndarray) -> None:
        if self._vbo is None or data.nbytes > self._capacity:
            if self._vbo is not None:
                self._vbo.release()
            self._capacity = int(data.nbytes * 1.25)
            self._vbo = self.ctx.buffer(reserve=self._capacity)
            self._vao = self.ctx.vertex_array(
                self._mesh_prog, [(self._vbo, "3f 3f 3f 2f", "in_pos", "in_normal", "in_color", "in_uv")]
            )
        self._vbo.write(data.tobytes())

    def render(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        eye: np.ndarray,
        target: np.ndarray,
        *,
        colors: np.ndarray | None = None,
        uv: np.ndarray | None = None,
        uv_faces: np.ndarray | None = None,
        shadow_radius: float = 0.45,
        ground: bool = True,
    ) -> np.ndarray:
        """Draw one frame; returns ``(H, W, 3) uint8``.

        vertices : (V, 3), faces : (T, 3); colors : (V, 3|4) uint8 per vertex; uv with
        uv_faces (per corner) or alone (per vertex) samples the texture set by
        :meth:`set_texture`.
        """
        ctx = self.ctx
        corners = faces.reshape(-1)
        normals = vertex_normals(vertices, faces)
        n = corners.size
        data = np.empty((n, 11), np.float32)
        data[:, 0:3] = vertices[corners]
        data[:, 3:6] = normals[corners]
        data[:, 6:9] = (colors[corners, :3] / 255.0) if colors is not None else (0.72, 0.70, 0.66)
        use_texture = uv is not None and self._texture is not None
        if use_texture:
            data[:, 9:11] = uv[uv_faces.reshape(-1)] if uv_faces is not None else uv[corners]
        else:
            data[:, 9:11] = 0.0
        self._upload(data)

        view = look_at(np.asarray(eye, float), np.asarray(target, float))
        proj = perspective(self.fovy, self.width / self.height, 0.05, 200.0)
        mvp = (proj @ view).astype(np.float32)
        self._msaa.use()
        ctx.enable(ctx.DEPTH_TEST)
        ctx.clear(0.93, 0.94, 0.96, 1.0, depth=1.0)
        mvp_bytes = mvp.T.copy().tobytes()  # GLSL matrices are column-major
        if ground:
            centre = vertices.mean(axis=0)
            self._ground_prog["mvp"].write(mvp_bytes)
            self._ground_prog["shadow_centre"].value = tuple(float(x) for x in centre)
            self._ground_prog["shadow_radius"].value = float(shadow_radius)
            self._ground_prog["eye"].value = tuple(float(x) for x in eye)
            self._ground_vao.render()
        prog = self._mesh_prog
        prog["mvp"].write(mvp_bytes)
        prog["eye"].value = tuple(float(x) for x in eye)
        prog["use_texture"].value = bool(use_texture)
        if use_texture:
            self._texture.use(0)
            prog["tex"].value = 0
        self._vao.render(vertices=n)
        ctx.copy_framebuffer(self._resolve, self._msaa)
        raw = self._resolve.read(components=3, alignment=1)
        return np.frombuffer(raw, np.uint8).reshape(self.height, self.width, 3)[::-1].copy()

    def release(self) -> None:
        self.ctx.release()
