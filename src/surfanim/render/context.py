"""The OpenGL plumbing both renderers share (moderngl over EGL: headless, Mesa or GPU).

``render.gl.OffscreenRenderer`` (videos) and ``appearance.views.ViewRenderer`` (calibrated
cameras) differ in their shaders and what they read back; the context, the texture, the vertex
buffer that grows with the mesh and the offscreen framebuffers with their readback are these.

The EGL context works without a display: on Mesa's software rasteriser (llvmpipe) where there
is no GPU, on the GPU where there is one. ``SURFANIM_EGL_DEVICE`` picks the EGL device (0, the
default, is the first GPU where there is one, else Mesa's software device).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from surfanim.errors import RenderError

__all__ = [
    "VertexBuffer",
    "Target",
    "require_moderngl",
    "create_context",
    "replace_texture",
    "write_matrix",
    "bind_texture",
    "flush",
]

#: How much larger than the mesh a vertex buffer is made when it must grow (so a sequence whose
#: meshes differ a little in size does not reallocate every frame).
BUFFER_GROWTH = 1.25


def require_moderngl():
    """The ``moderngl`` module.

    Raises
    ------
    RenderError
        Where moderngl (the ``render`` extra) is not installed.
    """
    try:
        import moderngl
    except ImportError:
        raise RenderError("rendering needs the 'render' extra: pip install 'surfanim[render]'") from None
    return moderngl


def current(method):
    """Run a renderer's method with its own context current (``self.ctx``).

    One process may hold several renderers (a capture's visibility pass, then a 4D Video
    Texture): EGL draws into whichever context was made current last, so without this a
    renderer created earlier would draw into, or with the state of, a later one.
    """
    import functools

    @functools.wraps(method)
    def run(self, *args, **kwargs):
        with self.ctx:
            return method(self, *args, **kwargs)

    return run


def create_context():
    """A standalone moderngl context on the EGL device ``SURFANIM_EGL_DEVICE`` (default 0).

    Returns
    -------
    moderngl.Context
        Release it with ``ctx.release()``.

    Raises
    ------
    RenderError
        Where moderngl is missing or no headless context can be made (no EGL library).
    """
    moderngl = require_moderngl()
    device = int(os.environ.get("SURFANIM_EGL_DEVICE", "0"))
    try:
        return moderngl.create_context(standalone=True, backend="egl", device_index=device)
    except Exception as exc:
        raise RenderError(
            f"cannot create a headless OpenGL context (EGL): {exc}. On Debian/Ubuntu install libegl1 libgl1-mesa-dri"
        ) from None


_GL_FLUSH: list = []


def flush() -> None:
    """``glFlush`` on the current context: start the queued passes now.

    moderngl has no ``flush``; its reads wait for the queue to drain, so on a software
    rasteriser the passes would start only when read. Flushed after drawing, they run in the
    rasteriser's threads while Python prepares the next frame (llvmpipe: a 640 x 480 video
    frame 28 -> 20 ms). Looked up once through EGL; a no-op where that is not possible.
    """
    if not _GL_FLUSH:
        fn = None
        try:
            import ctypes

            egl = ctypes.CDLL("libEGL.so.1")
            egl.eglGetProcAddress.restype = ctypes.c_void_p
            egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
            address = egl.eglGetProcAddress(b"glFlush")
            if address:
                fn = ctypes.CFUNCTYPE(None)(address)
        except (OSError, AttributeError):  # no EGL library: reads drain the queue anyway
            fn = None
        _GL_FLUSH.append(fn)
    if _GL_FLUSH[0] is not None:
        _GL_FLUSH[0]()


def replace_texture(ctx, old, image: np.ndarray | None):
    """Release texture ``old`` (if any) and upload ``image`` in its place.

    Parameters
    ----------
    ctx : moderngl.Context
        The context the texture lives in.
    old : moderngl.Texture or None
        The texture replaced (released here).
    image : (H, W, 3|4) uint8 or None
        Rows top-down, as images are stored; only the colour channels are uploaded (the shaders
        read ``.rgb``). Mipmapped, trilinear filtering.

    Returns
    -------
    moderngl.Texture or None
        None where ``image`` is None.
    """
    if old is not None:
        old.release()
    if image is None:
        return None
    moderngl = require_moderngl()
    img = np.ascontiguousarray(image[::-1, :, :3])  # image rows top-down; GL expects bottom-up
    tex = ctx.texture((img.shape[1], img.shape[0]), 3, img.tobytes())
    tex.build_mipmaps()
    tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
    return tex


def write_matrix(program, name: str, matrix: np.ndarray) -> None:
    """Set a ``mat4`` uniform of a program.

    Parameters
    ----------
    program : moderngl.Program
        The shader program.
    name : str
        The uniform.
    matrix : (4, 4) float
        Row-major, as numpy writes it (transposed here: GLSL matrices are column-major).
    """
    program[name].write(np.asarray(matrix, np.float32).T.copy().tobytes())


def bind_texture(program, texture) -> None:
    """Sample ``texture`` (unit 0) in ``program``'s ``tex`` and set its ``use_texture`` flag.

    Parameters
    ----------
    program : moderngl.Program
        A program with ``sampler2D tex`` and ``bool use_texture`` uniforms.
    texture : moderngl.Texture or None
        None turns texturing off.
    """
    program["use_texture"].value = texture is not None
    if texture is not None:
        texture.use(0)
        program["tex"].value = 0


class VertexBuffer:
    """One vertex buffer of interleaved float32 attributes and the vertex arrays reading it.

    Parameters
    ----------
    ctx : moderngl.Context
        The context the buffer lives in.
    layouts : dict
        Name -> ``(program, format, *attribute names)``, a moderngl buffer format such as
        ``"3f 8x4"`` (skipped bytes allowed). The buffer grows by ``BUFFER_GROWTH`` when a mesh
        does not fit, and the vertex arrays are made again over the new buffer.
    """

    def __init__(self, ctx, layouts: dict):
        self.ctx, self.layouts = ctx, layouts
        self.capacity = 0
        self._vbo: Any = None
        self.arrays: dict = {}

    def write(self, data: np.ndarray) -> None:
        """Upload vertex data, growing the buffer (and remaking the vertex arrays) if needed.

        Parameters
        ----------
        data : (N, K) float32
            One row per vertex, in the layouts' format.
        """
        if self._vbo is None or data.nbytes > self.capacity:
            if self._vbo is not None:
                self._vbo.release()
            self.capacity = int(data.nbytes * BUFFER_GROWTH)
            self._vbo = self.ctx.buffer(reserve=self.capacity)
            self.arrays = {
                name: self.ctx.vertex_array(program, [(self._vbo, fmt, *attributes)])
                for name, (program, fmt, *attributes) in self.layouts.items()
            }
        self._vbo.write(data.tobytes())

    def render(self, name: str, vertices: int) -> None:
        """Draw the first ``vertices`` vertices (triangles) with the vertex array ``name``.

        Parameters
        ----------
        name : str
            A key of the layouts.
        vertices : int
            Vertices drawn, three per triangle.
        """
        self.arrays[name].render(vertices=vertices)


class Target:
    """An offscreen framebuffer of ``width`` x ``height`` pixels with a depth buffer.

    Parameters
    ----------
    ctx : moderngl.Context
        The context the framebuffer lives in.
    width, height : int
        Pixels.
    samples : int
        Multisampling (0: none). With samples, a single-sample buffer receives the resolved
        image before it is read; the count is capped at the device's ``max_samples``.
    dtype : {"f1", "f4"}
        The colour buffer's channels: 8-bit unsigned (``f1``) or float32 (``f4``).
    """

    def __init__(self, ctx, width: int, height: int, *, samples: int = 0, dtype: str = "f1"):
        self.ctx, self.width, self.height, self.dtype = ctx, width, height, dtype
        size, n = (width, height), min(samples, ctx.max_samples)
        self.fbo = ctx.framebuffer(
            color_attachments=[ctx.renderbuffer(size, 4, samples=n, dtype=dtype)],
            depth_attachment=ctx.depth_renderbuffer(size, samples=n),
        )
        self._resolve = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4, dtype=dtype)]) if samples else None

    def begin(self, clear: tuple[float, float, float, float]) -> None:
        """Draw into this target from now on, depth-tested, cleared first.

        Parameters
        ----------
        clear : (4,) float
            RGBA the colour buffer is cleared to (depth to 1).
        """
        self.fbo.use()
        self.ctx.enable(self.ctx.DEPTH_TEST)
        self.ctx.clear(*clear, depth=1.0)

    def read(self, components: int = 4) -> np.ndarray:
        """Read back the colour buffer (resolved first where multisampled).

        Parameters
        ----------
        components : int
            Channels read, 1 to 4 (RGBA order).

        Returns
        -------
        (H, W, components) uint8 or float32
            uint8 for ``f1``, float32 for ``f4``; rows top-down. A read-only view on the read
            bytes: copy before writing to it.
        """
        fbo = self.fbo
        if self._resolve is not None:
            self.ctx.copy_framebuffer(self._resolve, fbo)
            fbo = self._resolve
        raw = fbo.read(components=components, dtype=self.dtype, alignment=1)
        pixels = np.frombuffer(raw, np.uint8 if self.dtype == "f1" else np.float32)
        return pixels.reshape(self.height, self.width, components)[::-1]
