"""Offscreen OpenGL rendering of meshes (moderngl over EGL: headless, Mesa or GPU)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from surfanim.data.geometry import vertex_normals
from surfanim.errors import RenderError
from surfanim.render.camera import look_at, perspective
from surfanim.render.context import (
    Target,
    VertexBuffer,
    bind_texture,
    create_context,
    current,
    flush,
    replace_texture,
    require_moderngl,
    write_matrix,
)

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
    where there is no GPU, on the GPU where there is one (see ``surfanim.render.context``).
    Call :meth:`release` when done.

    Parameters
    ----------
    width, height : int
        Image size, pixels, 16 to 8192.
    samples : int
        Multisampling (0: none; capped at the device's maximum).
    fovy : float
        Vertical field of view, degrees.

    Attributes
    ----------
    renderer_name : str
        The OpenGL renderer (``GL_RENDERER``, such as ``llvmpipe``).

    Raises
    ------
    RenderError
        Where moderngl is missing, no headless context can be made, or the size is out of
        range.
    """

    def __init__(self, width: int = 640, height: int = 480, *, samples: int = 4, fovy: float = 35.0):
        require_moderngl()
        if width < 16 or height < 16 or width > 8192 or height > 8192:
            raise RenderError(f"image size {width}x{height} is out of range (16..8192)")
        self.ctx = ctx = create_context()
        self.width, self.height, self.fovy = width, height, fovy
        self._target = Target(ctx, width, height, samples=samples)
        self._mesh_prog = ctx.program(vertex_shader=_MESH_VS, fragment_shader=_MESH_FS)
        self._ground_prog = ctx.program(vertex_shader=_GROUND_VS, fragment_shader=_GROUND_FS)
        self._texture = None
        self._mesh = VertexBuffer(
            ctx, {"mesh": (self._mesh_prog, "3f 3f 3f 2f", "in_pos", "in_normal", "in_color", "in_uv")}
        )
        size = 60.0
        quad = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, -1], [1, 0, 1], [-1, 0, 1]], np.float32) * size
        self._ground = VertexBuffer(ctx, {"ground": (self._ground_prog, "3f", "in_pos")})
        self._ground.write(quad)
        self.renderer_name = ctx.info.get("GL_RENDERER", "unknown")

    @current
    def set_texture(self, image: np.ndarray | None) -> None:
        """Set the texture of ``uv``-mapped renders, replacing any earlier one.

        Parameters
        ----------
        image : (H, W, 3|4) uint8 or None
            Rows top-down; None: no texture.
        """
        self._texture = replace_texture(self.ctx, self._texture, image)

    @current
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
        """Draw one frame of a mesh, lit, on the ground grid.

        Parameters
        ----------
        vertices : (V, 3) float32
            Metres.
        faces : (T, 3) int
            Triangles.
        eye, target : (3,) float
            Camera position and the point it looks at, metres.
        colors : (V, 3|4) uint8, optional
            Per-vertex colours (alpha ignored); default a plain clay colour.
        uv : (U, 2) float, optional
            Texture coordinates of the texture set by :meth:`set_texture` (which then
            replaces the colours).
        uv_faces : (T, 3) int, optional
            Per-corner indices into ``uv``; without them ``uv`` is per vertex.
        shadow_radius : float
            Radius of the soft contact shadow under the mesh's centroid, metres.
        ground : bool
            Draw the ground grid and shadow.

        Returns
        -------
        (H, W, 3) uint8
            The image, rows top-down.
        """
        data, textured = self._vertex_data(vertices, faces, colors, uv, uv_faces)
        self._draw(data, textured, vertices, eye, target, shadow_radius, ground)
        return self._target.read(3).copy()

    def stream(self, frames) -> Iterator[np.ndarray]:
        """:meth:`render` of many frames, each drawn while the next one's vertex data is made.

        Parameters
        ----------
        frames : iterable of dict
            :meth:`render`'s arguments per frame (``vertices``, ``faces``, ``eye``, ``target``
            and the optional ones).

        Yields
        ------
        (H, W, 3) uint8
            The images, in order.
        """
        jobs = iter(frames)
        job = next(jobs, None)
        data = self._job_data(job) if job is not None else None
        while job is not None:
            assert data is not None  # made with its job
            with self.ctx:
                self._draw(
                    *data,
                    job["vertices"],
                    job["eye"],
                    job["target"],
                    job.get("shadow_radius", 0.45),
                    job.get("ground", True),
                )
                flush()  # the rasteriser works on this frame while the next one's data is made
            following = next(jobs, None)
            data = self._job_data(following) if following is not None else None
            with self.ctx:
                image = self._target.read(3).copy()
            yield image
            job = following

    def _job_data(self, job: dict) -> tuple[np.ndarray, bool]:
        return self._vertex_data(job["vertices"], job["faces"], job.get("colors"), job.get("uv"), job.get("uv_faces"))

    def _vertex_data(self, vertices, faces, colors, uv, uv_faces) -> tuple[np.ndarray, bool]:
        """One row per triangle corner (position, normal, colour 0-1, uv), and whether the
        texture is drawn."""
        corners = faces.reshape(-1)
        normals = vertex_normals(vertices, faces)
        n = corners.size
        data = np.empty((n, 11), np.float32)
        data[:, 0:3] = vertices[corners]
        data[:, 3:6] = normals[corners]
        data[:, 6:9] = (colors[corners, :3] / 255.0) if colors is not None else (0.72, 0.70, 0.66)
        textured = uv is not None and self._texture is not None
        if textured:
            assert uv is not None
            data[:, 9:11] = uv[uv_faces.reshape(-1)] if uv_faces is not None else uv[corners]
        else:
            data[:, 9:11] = 0.0
        return data, textured

    def _draw(self, data, use_texture: bool, vertices, eye, target, shadow_radius, ground) -> None:
        """Upload ``data`` and draw the ground and the mesh into the target (not read yet)."""
        self._mesh.write(data)
        n = len(data)

        view = look_at(np.asarray(eye, float), np.asarray(target, float))
        proj = perspective(self.fovy, self.width / self.height, 0.05, 200.0)
        mvp = proj @ view
        self._target.begin((0.93, 0.94, 0.96, 1.0))
        if ground:
            centre = vertices.mean(axis=0)
            write_matrix(self._ground_prog, "mvp", mvp)
            self._ground_prog["shadow_centre"].value = tuple(float(x) for x in centre)
            self._ground_prog["shadow_radius"].value = float(shadow_radius)
            self._ground_prog["eye"].value = tuple(float(x) for x in eye)
            self._ground.render("ground", 6)
        prog = self._mesh_prog
        write_matrix(prog, "mvp", mvp)
        prog["eye"].value = tuple(float(x) for x in eye)
        bind_texture(prog, self._texture if use_texture else None)
        self._mesh.render("mesh", n)

    def release(self) -> None:
        """Release the OpenGL context (and with it every buffer and texture)."""
        self.ctx.release()
