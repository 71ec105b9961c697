"""Rendering a mesh exactly as a calibrated camera sees it (moderngl over EGL).

Two outputs per camera:

- ``image``: the textured surface under the studio's fixed, view-independent lighting (two
  lights and ambient, Lambertian), so that any camera's picture of a surface point has the same
  colour, as a diffuse real capture would; background black, with a mask.
- ``positions``: the world position of the visible surface at every pixel (float32) and the
  camera depth (its z), inf on the background: what visibility tests and re-projection need.
"""

from __future__ import annotations

import numpy as np

from surfanim.appearance.cameras import Camera
from surfanim.data.geometry import vertex_normals
from surfanim.errors import RenderError

_VS = """
#version 330
uniform mat4 mvp;
in vec3 in_pos; in vec3 in_normal; in vec2 in_uv;
out vec3 v_normal; out vec2 v_uv; out vec3 v_pos;
void main() { gl_Position = mvp * vec4(in_pos, 1.0); v_normal = in_normal; v_uv = in_uv; v_pos = in_pos; }
"""
_IMAGE_FS = """
#version 330
uniform sampler2D tex; uniform bool use_texture;
in vec3 v_normal; in vec2 v_uv; in vec3 v_pos;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    vec3 base = use_texture ? texture(tex, v_uv).rgb : vec3(0.72, 0.70, 0.66);
    // Studio lights, the same for every camera: a key from above-front, a fill, ambient.
    float key = max(dot(n, normalize(vec3(0.3, 0.8, 0.5))), 0.0);
    float fill = max(dot(n, normalize(vec3(-0.5, 0.4, -0.6))), 0.0);
    f_color = vec4(base * (0.38 + 0.5 * key + 0.25 * fill), 1.0);
}
"""
_BARY_VS = """
#version 330
uniform mat4 mvp;
in vec3 in_pos; in vec3 in_bary;
out vec3 v_bary;
void main() { gl_Position = mvp * vec4(in_pos, 1.0); v_bary = in_bary; }
"""
_BARY_FS = """
#version 330
in vec3 v_bary;
out vec4 f_out;
// The triangle's index (exact in float32 below 2^24 triangles) and two barycentrics.
void main() { f_out = vec4(float(gl_PrimitiveID), v_bary.x, v_bary.y, 1.0); }
"""
_POS_FS = """
#version 330
in vec3 v_normal; in vec2 v_uv; in vec3 v_pos;
out vec4 f_pos;
void main() { f_pos = vec4(v_pos, 1.0); }
"""


class ViewRenderer:
    """Renders meshes from calibrated cameras; one EGL context, reused."""

    def __init__(self):
        try:
            import moderngl
        except ImportError:
            raise RenderError("rendering needs the 'render' extra: pip install 'surfanim[render]'") from None
        import os

        device = int(os.environ.get("SURFANIM_EGL_DEVICE", "0"))
        try:
            self.ctx = moderngl.create_context(standalone=True, backend="egl", device_index=device)
        except Exception as exc:
            raise RenderError(f"cannot create a headless OpenGL context (EGL): {exc}") from None
        self._image_prog = self.ctx.program(vertex_shader=_VS, fragment_shader=_IMAGE_FS)
        self._pos_prog = self.ctx.program(vertex_shader=_VS, fragment_shader=_POS_FS)
        self._bary_prog = self.ctx.program(vertex_shader=_BARY_VS, fragment_shader=_BARY_FS)
        self._fbos: dict = {}
        self._texture = None
        self._vbo = None
        self._vaos: dict = {}
        self._capacity = 0
        self._corner_bary = np.zeros((0, 3), np.float32)

    def set_texture(self, image: np.ndarray | None) -> None:
        import moderngl

        if self._texture is not None:
            self._texture.release()
            self._texture = None
        if image is not None:
            img = np.ascontiguousarray(image[::-1, :, :3])
            self._texture = self.ctx.texture((img.shape[1], img.shape[0]), 3, img.tobytes())
            self._texture.build_mipmaps()
            self._texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)

    def _fbo(self, w: int, h: int, kind: str):
        key = (w, h, kind)
        if key not in self._fbos:
            ctx = self.ctx
            if kind == "image":
                color = ctx.renderbuffer((w, h), 4, samples=min(4, ctx.max_samples))
                depth = ctx.depth_renderbuffer((w, h), samples=min(4, ctx.max_samples))
                resolve = ctx.framebuffer(color_attachments=[ctx.renderbuffer((w, h), 4)])
                self._fbos[key] = (ctx.framebuffer(color_attachments=[color], depth_attachment=depth), resolve)
            else:
                color = ctx.renderbuffer((w, h), 4, dtype="f4")
                self._fbos[key] = (ctx.framebuffer(color_attachments=[color], depth_attachment=ctx.depth_renderbuffer((w, h))),
                                   None)
        return self._fbos[key]

    def _upload(self, vertices, faces, uv, uv_faces, *, normals: bool = True) -> int:
        corners = np.asarray(faces).reshape(-1)
        data = np.empty((corners.size, 11), np.float32)
        data[:, 0:3] = vertices[corners]
        # Only the lit image needs normals; the geometric passes skip computing them.
        data[:, 3:6] = vertex_normals(vertices, faces)[corners] if normals else 0.0
        if uv is not None:
            data[:, 6:8] = uv[np.asarray(uv_faces).reshape(-1)] if uv_faces is not None else uv[corners]
        else:
            data[:, 6:8] = 0.0
        if len(self._corner_bary) != len(corners):  # the same for every mesh of one connectivity
            self._corner_bary = np.tile(np.eye(3, dtype=np.float32), (len(corners) // 3, 1))
        data[:, 8:11] = self._corner_bary
        if self._vbo is None or data.nbytes > self._capacity:
            if self._vbo is not None:
                self._vbo.release()
            self._capacity = int(data.nbytes * 1.25)
            self._vbo = self.ctx.buffer(reserve=self._capacity)
            self._vaos = {  # the position pass reads only the position (the rest is skipped)
                "image": self.ctx.vertex_array(self._image_prog, [(self._vbo, "3f 3f 2f 3x4", "in_pos", "in_normal", "in_uv")]),
                "pos": self.ctx.vertex_array(self._pos_prog, [(self._vbo, "3f 8x4", "in_pos")]),
                "bary": self.ctx.vertex_array(self._bary_prog, [(self._vbo, "3f 5x4 3f", "in_pos", "in_bary")]),
            }
        self._vbo.write(data.tobytes())
        return corners.size

    def image(self, vertices, faces, camera: Camera, *, uv=None, uv_faces=None) -> tuple[np.ndarray, np.ndarray]:
        """``(H, W, 3) uint8`` picture and ``(H, W) bool`` mask of the surface."""
        n = self._upload(np.asarray(vertices, np.float32), faces, uv, uv_faces)
        fbo, resolve = self._fbo(camera.width, camera.height, "image")
        fbo.use()
        self.ctx.enable(self.ctx.DEPTH_TEST)
        self.ctx.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self._image_prog["mvp"].write(camera.gl_projection().astype(np.float32).T.copy().tobytes())
        use_tex = uv is not None and self._texture is not None
        self._image_prog["use_texture"].value = bool(use_tex)
        if use_tex:
            self._texture.use(0)
            self._image_prog["tex"].value = 0
        self._vaos["image"].render(vertices=n)
        self.ctx.copy_framebuffer(resolve, fbo)
        raw = np.frombuffer(resolve.read(components=4, alignment=1), np.uint8)
        rgba = raw.reshape(camera.height, camera.width, 4)[::-1]
        return np.ascontiguousarray(rgba[..., :3]), rgba[..., 3] > 127

    def positions(self, vertices, faces, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        """World position ``(H, W, 3) float32`` of the visible surface and camera depth
        ``(H, W) float32`` (inf where no surface)."""
        n = self._upload(np.asarray(vertices, np.float32), faces, None, None, normals=False)
        fbo, _ = self._fbo(camera.width, camera.height, "pos")
        fbo.use()
        self.ctx.enable(self.ctx.DEPTH_TEST)
        self.ctx.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self._pos_prog["mvp"].write(camera.gl_projection().astype(np.float32).T.copy().tobytes())
        self._vaos["pos"].render(vertices=n)
        raw = np.frombuffer(fbo.read(components=4, dtype="f4", alignment=1), np.float32)
        p = raw.reshape(camera.height, camera.width, 4)[::-1]
        mask = p[..., 3] > 0.5
        pos = np.ascontiguousarray(p[..., :3])
        depth = np.full(mask.shape, np.inf, np.float32)
        depth[mask] = camera.to_camera(pos[mask].reshape(-1, 3))[:, 2]
        return pos, depth

    def barycentric(self, vertices, faces, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        """Which triangle every pixel sees, ``(H, W) int32`` (-1 on the background), and where
        in it, ``(H, W, 3) float32`` barycentric weights of its corners: the correspondence a
        re-textured proxy needs (vertex i of the proxy is vertex i of every source)."""
        n = self._upload(np.asarray(vertices, np.float32), faces, None, None, normals=False)
        fbo, _ = self._fbo(camera.width, camera.height, "pos")
        fbo.use()
        self.ctx.enable(self.ctx.DEPTH_TEST)
        self.ctx.clear(-1.0, 0.0, 0.0, 0.0, depth=1.0)
        self._bary_prog["mvp"].write(camera.gl_projection().astype(np.float32).T.copy().tobytes())
        self._vaos["bary"].render(vertices=n)
        raw = np.frombuffer(fbo.read(components=4, dtype="f4", alignment=1), np.float32)
        p = raw.reshape(camera.height, camera.width, 4)[::-1]
        mask = p[..., 3] > 0.5
        tri = np.where(mask, np.rint(p[..., 0]), -1).astype(np.int32)
        b = np.zeros(p.shape[:2] + (3,), np.float32)
        b[..., 0], b[..., 1] = p[..., 1], p[..., 2]
        b[..., 2] = np.where(mask, 1.0 - p[..., 1] - p[..., 2], 0.0)
        return tri, b

    def release(self) -> None:
        self.ctx.release()
