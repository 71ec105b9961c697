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
from surfanim.render.context import (
    Target,
    VertexBuffer,
    bind_texture,
    create_context,
    current,
    flush,
    replace_texture,
    write_matrix,
)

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
    """Renders meshes from calibrated cameras; one EGL context, reused (see
    ``surfanim.render.context``).

    Images are the camera's size (``camera.height`` x ``camera.width``); render targets are
    kept per size. Call :meth:`release` when done.

    Raises
    ------
    RenderError
        Where moderngl is missing or no headless OpenGL context can be made.
    """

    def __init__(self):
        self.ctx = create_context()
        self._image_prog = self.ctx.program(vertex_shader=_VS, fragment_shader=_IMAGE_FS)
        self._pos_prog = self.ctx.program(vertex_shader=_VS, fragment_shader=_POS_FS)
        self._bary_prog = self.ctx.program(vertex_shader=_BARY_VS, fragment_shader=_BARY_FS)
        self._targets: dict = {}
        self._texture = None
        self._buffer = VertexBuffer(
            self.ctx,
            {  # the position pass reads only the position (the rest is skipped)
                "image": (self._image_prog, "3f 3f 2f 3x4", "in_pos", "in_normal", "in_uv"),
                "pos": (self._pos_prog, "3f 8x4", "in_pos"),
                "bary": (self._bary_prog, "3f 5x4 3f", "in_pos", "in_bary"),
            },
        )
        self._corner_bary = np.zeros((0, 3), np.float32)

    @current
    def set_texture(self, image: np.ndarray | None) -> None:
        """Set the texture of ``uv``-mapped images, replacing any earlier one; ``image`` as
        :meth:`surfanim.render.gl.OffscreenRenderer.set_texture`."""
        self._texture = replace_texture(self.ctx, self._texture, image)

    def _target(self, w: int, h: int, kind: str, slot: int = 0) -> Target:
        key = (w, h, kind, slot)
        if key not in self._targets:
            # The picture is multisampled; positions and barycentrics are exact float32 samples.
            self._targets[key] = (
                Target(self.ctx, w, h, samples=4) if kind == "image" else Target(self.ctx, w, h, dtype="f4")
            )
        return self._targets[key]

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
        self._buffer.write(data)
        return corners.size

    @current
    def image(self, vertices, faces, camera: Camera, *, uv=None, uv_faces=None) -> tuple[np.ndarray, np.ndarray]:
        """The surface as the camera sees it, under the studio's fixed lights.

        Parameters
        ----------
        vertices : (V, 3) float
            Metres.
        faces : (T, 3) int
            Triangles.
        camera : Camera
            The view.
        uv : (U, 2) float, optional
            Texture coordinates (origin bottom-left) of the texture set by
            :meth:`set_texture`; without them (or a texture) the surface is plain grey.
        uv_faces : (T, 3) int, optional
            Per-corner indices into ``uv``; without them ``uv`` is per vertex.

        Returns
        -------
        image : (H, W, 3) uint8
            The picture, black on the background.
        mask : (H, W) bool
            The pixels the surface covers.
        """
        n = self._upload(np.asarray(vertices, np.float32), faces, uv, uv_faces)
        return self._draw_image(n, camera, textured=uv is not None)

    @current
    def positions(self, vertices, faces, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        """Where the visible surface is at every pixel.

        Parameters
        ----------
        vertices, faces, camera
            As :meth:`image`.

        Returns
        -------
        positions : (H, W, 3) float32
            World position of the visible surface, metres (0 where no surface).
        depth : (H, W) float32
            Camera depth (z) of it, metres; inf where no surface.
        """
        n = self._upload(np.asarray(vertices, np.float32), faces, None, None, normals=False)
        return self._draw_positions(n, camera)

    @current
    def views(
        self, vertices, faces, cameras: list[Camera], *, uv=None, uv_faces=None, images: bool = True
    ) -> tuple[np.ndarray | None, np.ndarray]:
        """One mesh as every camera of a rig sees it: :meth:`image` and :meth:`positions`'s
        depth per camera, the mesh uploaded once (a capture renders each frame C times).

        Parameters
        ----------
        vertices, faces, uv, uv_faces
            As :meth:`image`.
        cameras : list of Camera
            The C cameras, of one image size.
        images : bool
            Also the lit pictures (False: depth maps only, what visibility needs).

        Returns
        -------
        images : (C, H, W, 3) uint8 or None
            Each camera's :meth:`image` (None without ``images``).
        depths : (C, H, W) float32
            Each camera's :meth:`positions` depth.
        """
        n = self._upload(np.asarray(vertices, np.float32), faces, uv, uv_faces, normals=images)
        h, w = cameras[0].height, cameras[0].width
        pictures = np.empty((len(cameras), h, w, 3), np.uint8) if images else None
        depths = np.empty((len(cameras), h, w), np.float32)
        # Every camera's passes are queued before the first is read, each into a target of its
        # own: a software rasteriser works through the queue while the reads convert (one
        # target, read after each pass, waits out every pass in turn).
        for c, cam in enumerate(cameras):
            if pictures is not None:
                self._pass_image(n, cam, textured=uv is not None, slot=c)
            self._pass_positions(n, cam, slot=c)
            flush()  # rasterising starts while the next camera's passes are queued
        for c, cam in enumerate(cameras):
            if pictures is not None:
                pictures[c] = self._read_image(cam, slot=c)[0]
            depths[c] = self._read_positions(cam, slot=c)[1]
        return pictures, depths

    def _draw_image(self, n: int, camera: Camera, *, textured: bool) -> tuple[np.ndarray, np.ndarray]:
        self._pass_image(n, camera, textured=textured)
        return self._read_image(camera)

    def _pass_image(self, n: int, camera: Camera, *, textured: bool, slot: int = 0) -> None:
        target = self._target(camera.width, camera.height, "image", slot)
        target.begin((0.0, 0.0, 0.0, 0.0))
        write_matrix(self._image_prog, "mvp", camera.gl_projection())
        bind_texture(self._image_prog, self._texture if textured else None)
        self._buffer.render("image", n)

    def _read_image(self, camera: Camera, *, slot: int = 0) -> tuple[np.ndarray, np.ndarray]:
        rgba = self._target(camera.width, camera.height, "image", slot).read(4)
        return np.ascontiguousarray(rgba[..., :3]), rgba[..., 3] > 127

    def _draw_positions(self, n: int, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        self._pass_positions(n, camera)
        return self._read_positions(camera)

    def _pass_positions(self, n: int, camera: Camera, *, slot: int = 0) -> None:
        target = self._target(camera.width, camera.height, "pos", slot)
        target.begin((0.0, 0.0, 0.0, 0.0))
        write_matrix(self._pos_prog, "mvp", camera.gl_projection())
        self._buffer.render("pos", n)

    def _read_positions(self, camera: Camera, *, slot: int = 0) -> tuple[np.ndarray, np.ndarray]:
        p = self._target(camera.width, camera.height, "pos", slot).read(4)
        mask = p[..., 3] > 0.5
        pos = np.ascontiguousarray(p[..., :3])
        depth = np.full(mask.shape, np.inf, np.float32)
        depth[mask] = camera.to_camera(pos[mask].reshape(-1, 3))[:, 2]
        return pos, depth

    @current
    def barycentric(self, vertices, faces, camera: Camera) -> tuple[np.ndarray, np.ndarray]:
        """Which triangle every pixel sees, and where in it.

        The correspondence a re-textured proxy needs (vertex i of the proxy is vertex i of every
        source).

        Parameters
        ----------
        vertices, camera
            As :meth:`image`.
        faces : (T, 3) int
            Triangles, fewer than 2**24 (the index travels as float32).

        Returns
        -------
        tri : (H, W) int32
            Index into ``faces`` of the triangle seen, -1 on the background.
        bary : (H, W, 3) float32
            Barycentric weights of that triangle's corners (0 on the background).
        """
        n = self._upload(np.asarray(vertices, np.float32), faces, None, None, normals=False)
        target = self._target(camera.width, camera.height, "pos")
        target.begin((-1.0, 0.0, 0.0, 0.0))
        write_matrix(self._bary_prog, "mvp", camera.gl_projection())
        self._buffer.render("bary", n)
        p = target.read(4)
        mask = p[..., 3] > 0.5
        tri = np.where(mask, np.rint(p[..., 0]), -1).astype(np.int32)
        b = np.zeros(p.shape[:2] + (3,), np.float32)
        b[..., 0], b[..., 1] = p[..., 1], p[..., 2]
        b[..., 2] = np.where(mask, 1.0 - p[..., 1] - p[..., 2], 0.0)
        return tri, b

    def release(self) -> None:
        """Release the OpenGL context (and with it every buffer and texture)."""
        self.ctx.release()
