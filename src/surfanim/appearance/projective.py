"""4D Video Textures at interactive rates: each source's view-dependent render in one GL pass.

The same rendering as the reference (``fvv.render_view`` per source, then
``fvv.blend_renders``), moved from per-pixel numpy gathers into a fragment shader: the proxy is
rasterised from the view with the *source* frame's vertex positions as a varying, so every
fragment knows its point on the source frame (the perspective-correct barycentric
interpolation the reference does from its triangle/barycentric map); the fragment projects that
point into the capture's cameras (the same pinhole and lens model as
``Camera.project``), finds which cameras see its triangle (a per-triangle bit mask from the
capture's per-vertex visibility, fetched by ``gl_PrimitiveID``), weighs them by the
unstructured-lumigraph rule (``fvv.lumigraph_weights``: the k nearest in angle to the view's
ray) and samples their images bilinearly from one texture array. One pass per source with a
non-zero weight; the optical-flow alignment and the weighted blend stay ``fvv.blend_renders``.

What moves to the GPU (or to llvmpipe's JIT-compiled, threaded rasteriser on a CPU) is what
cost the reference its time: the gathers over every pixel and camera. A source frame's images,
visibility bits and vertices are uploaded once and kept (least recently used first out, within
``cache_bytes``), so a cyclic motion that shows the same captured frames again pays no upload.

Where a capture has more cameras than the shader's bit mask holds (``MAX_CAMERAS``), or no
OpenGL context can be made, use the reference (``texture.texture_frame``).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from surfanim.appearance.cameras import Camera
from surfanim.blend.align import align_rigid_y
from surfanim.data.geometry import rotation_y
from surfanim.errors import InputError
from surfanim.lru import ByteBudgetLRU
from surfanim.render.context import create_context, current, flush, require_moderngl, write_matrix

__all__ = ["MAX_CAMERAS", "ProjectiveTexturer", "face_bits"]

#: Cameras a capture may have for the shader (two 32-bit visibility words per triangle).
MAX_CAMERAS = 64

_VS = """
#version 330
uniform mat4 mvp;
in vec3 in_proxy;
in vec3 in_source;
out vec3 v_source;
void main() { gl_Position = mvp * vec4(in_proxy, 1.0); v_source = in_source; }
"""

# NCAM and KBLEND are substituted per program (loops of fixed length unroll in any driver).
_FS = """
#version 330
#define NCAM %(cameras)d
#define KBLEND %(k)d
#define NONE 1e30
uniform vec3 eye;                      // the view's centre in the source frame's coordinates
uniform mat4 world_to_camera[NCAM];    // R | t
uniform vec4 intrinsics[NCAM];         // fx, fy, cx, cy
uniform vec4 lens[NCAM];               // k1, k2, p1, p2
uniform vec4 extra[NCAM];              // k3, skew, width, height
uniform vec3 centres[NCAM];
uniform sampler2DArray images;         // one layer per camera, rows top-down
uniform usampler2D seen_by;            // per triangle: bit c set when camera c sees all corners
uniform int seen_width;
in vec3 v_source;
out vec4 f_color;

void main() {
    int id = gl_PrimitiveID;
    uvec2 bits = texelFetch(seen_by, ivec2(id %% seen_width, id / seen_width), 0).rg;
    vec3 p = v_source;
    vec3 to_eye = normalize(eye - p);
    // Cosines order the cameras as their angles do (reversed); acos only for the chosen.
    float cosine[NCAM];
    for (int c = 0; c < NCAM; ++c) {
        uint word = c < 32 ? bits.x : bits.y;
        bool seen = ((word >> uint(c & 31)) & 1u) != 0u;
        cosine[c] = seen ? clamp(dot(normalize(centres[c] - p), to_eye), -1.0, 1.0) : -NONE;
    }
    // The KBLEND smallest angles (ties broken by camera), then the next one: the lumigraph
    // threshold. Only those KBLEND can have a weight, so only they are projected and sampled
    // (a SIMD rasteriser runs a branch for every lane when any lane takes it).
    int chosen[KBLEND];
    float angle[KBLEND];
    bool taken[NCAM];
    for (int c = 0; c < NCAM; ++c) taken[c] = false;
    float threshold = NONE;
    float largest = -1.0;  // the largest angle chosen, should fewer than KBLEND + 1 see it
    for (int s = 0; s <= KBLEND; ++s) {
        float best = -NONE;
        int best_c = -1;
        for (int c = 0; c < NCAM; ++c) {
            if (!taken[c] && cosine[c] > best) { best = cosine[c]; best_c = c; }
        }
        float a = best_c >= 0 ? acos(best) : NONE;
        if (s < KBLEND) { chosen[s] = best_c; angle[s] = a; } else { threshold = a; }
        if (best_c >= 0) { taken[best_c] = true; largest = a; }
    }
    if (threshold >= NONE) {  // fewer cameras see the point: widen past the largest seen
        threshold = largest * 1.5 + 1e-3;
    }
    vec3 colour = vec3(0.0);
    float total = 0.0;
    for (int s = 0; s < KBLEND; ++s) {
        int c = chosen[s];
        if (c < 0) continue;
        float w = max(1.0 - angle[s] / threshold, 0.0) / (angle[s] + 1e-4);
        if (w <= 0.0) continue;
        vec4 x = world_to_camera[c] * vec4(p, 1.0);
        if (x.z <= 0.0) continue;
        float a = x.x / x.z, b = x.y / x.z;
        float r2 = a * a + b * b;
        float radial = 1.0 + lens[c].x * r2 + lens[c].y * r2 * r2 + extra[c].x * r2 * r2 * r2;
        float ad = a * radial + 2.0 * lens[c].z * a * b + lens[c].w * (r2 + 2.0 * a * a);
        float bd = b * radial + lens[c].z * (r2 + 2.0 * b * b) + 2.0 * lens[c].w * a * b;
        vec2 uv = vec2(intrinsics[c].x * ad + extra[c].y * bd + intrinsics[c].z, intrinsics[c].y * bd + intrinsics[c].w);
        vec2 size = extra[c].zw;
        if (any(lessThan(uv, vec2(-0.5))) || any(greaterThan(uv, size - 0.5))) continue;
        colour += w * texture(images, vec3((uv + 0.5) / size, float(c))).rgb;
        total += w;
    }
    // alpha: 1 coloured by some camera, 0.5 the proxy without colour, 0 the background.
    f_color = total > 0.0 ? vec4(colour / total, 1.0) : vec4(0.0, 0.0, 0.0, 0.5);
}
"""

_COVER_FS = """
#version 330
in vec3 v_source;
out vec4 f_color;
void main() { f_color = vec4(0.0, 0.0, 0.0, 0.5); }
"""


def face_bits(visibility: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per triangle, which cameras see all three of its corners, as two 32-bit words.

    Parameters
    ----------
    visibility : (C, V) bool
        Which vertices each camera sees (C <= ``MAX_CAMERAS``).
    faces : (T, 3) int
        Triangles.

    Returns
    -------
    (T, 2) uint32
        Bit c of word c // 32 set where camera c sees the triangle (the reference's rule:
        ``fvv.render_view``'s ``face_seen``).
    """
    seen = np.asarray(np.asarray(visibility, bool)[:, faces].all(axis=-1))  # (C, T)
    T = seen.shape[1]
    words = np.zeros((T, 2), np.uint32)
    for w in range(2):  # at most two words: no loop over cameras or triangles
        block = seen[32 * w : 32 * (w + 1)]
        if len(block):
            weights = (np.uint64(1) << np.arange(len(block), dtype=np.uint64)).astype(np.uint64)
            words[:, w] = (block.T.astype(np.uint64) @ weights).astype(np.uint32)
    return words


class ProjectiveTexturer:
    """Draws 4D Video Texture frames of one connectivity in one GL pass per source.

    Parameters
    ----------
    faces : (T, 3) int
        The connectivity of the proxy and of every source (fewer than 2**24 triangles).
    k : int
        Capture cameras blended per pixel, at most (as the reference).
    cache_bytes : int
        Upper bound of the uploaded source frames kept (images, visibility, vertices).
    preset, flow_size : optional
        The optical flow's DIS preset and resolution (``fvv.align_by_flow``); default the
        reference's.

    Raises
    ------
    RenderError
        No headless OpenGL context.

    Notes
    -----
    Call :meth:`release` when done; one context per texturer (``render.context``).
    """

    def __init__(
        self,
        faces: np.ndarray,
        *,
        k: int = 3,
        cache_bytes: int = 512 * 2**20,
        preset: str | None = None,
        flow_size: int | None = None,
    ):
        self.preset, self.flow_size = preset, flow_size
        self.ctx = create_context()
        self.faces = np.ascontiguousarray(faces, np.int32)
        self.k, self.cache_bytes = int(k), int(cache_bytes)
        self._programs: dict = {}
        self._cover = self.ctx.program(vertex_shader=_VS, fragment_shader=_COVER_FS)
        self._ibo = self.ctx.buffer(self.faces.tobytes())
        # Vertices past the largest index are drawn by no triangle: the proxy buffer holds the
        # ones that are (a mesh with unreferenced vertices still fits).
        self._n = max(1, int(self.faces.max(initial=0)) + 1)
        self._proxy = self.ctx.buffer(reserve=self._n * 12)
        # The depth pre-pass and coverage read only the proxy: one vertex array for them all.
        self._cover_vao = self.ctx.vertex_array(
            self._cover, [(self._proxy, "3f", "in_proxy")], index_buffer=self._ibo, index_element_size=4
        )
        self._targets: dict = {}
        self._depths: dict = {}
        self._cache: ByteBudgetLRU[dict] = ByteBudgetLRU(self.cache_bytes, on_evict=_release_source)
        self.uploads = 0  # source frames uploaded (cache misses), for figures

    def _program(self, cameras: int):
        if cameras > MAX_CAMERAS:
            raise InputError(
                f"{cameras} capture cameras: the real-time 4D Video Textures take at most {MAX_CAMERAS} "
                "(use the reference renderer)"
            )
        key = cameras
        if key not in self._programs:
            fs = _FS % {"cameras": cameras, "k": self.k}
            self._programs[key] = self.ctx.program(vertex_shader=_VS, fragment_shader=fs)
        return self._programs[key]

    def _target(self, w: int, h: int, slot: int = 0):
        """Framebuffer ``slot`` of size (w, h): one per source of a frame, all on one depth
        buffer (the proxy's depth from the view is the same for every source)."""
        if (w, h, slot) not in self._targets:
            if (w, h) not in self._depths:
                self._depths[(w, h)] = self.ctx.depth_renderbuffer((w, h))
            self._targets[(w, h, slot)] = self.ctx.framebuffer(
                color_attachments=[self.ctx.renderbuffer((w, h), 4)], depth_attachment=self._depths[(w, h)]
            )
        return self._targets[(w, h, slot)]

    def _source(self, source) -> dict:
        """The GL objects of one source frame: uploaded on first use, then kept (LRU)."""
        key = (id(source.capture), int(source.index))
        entry = self._cache.get(key)
        if entry is not None:
            return entry
        moderngl = require_moderngl()
        cams = source.capture.cameras
        images = np.ascontiguousarray(source.images)  # (C, H, W, 3): read from the store here
        C, H, W = images.shape[:3]
        layers = self.ctx.texture_array((W, H, C), 3, images.tobytes())
        layers.filter = (moderngl.LINEAR, moderngl.LINEAR)
        layers.repeat_x = layers.repeat_y = False  # clamp to the edge, as the reference
        bits = face_bits(source.visibility, self.faces)
        width = min(len(bits), 4096)
        rows = -(-len(bits) // width)
        padded = np.zeros((rows * width, 2), np.uint32)
        padded[: len(bits)] = bits
        seen = self.ctx.texture((width, rows), 2, padded.tobytes(), dtype="u4")
        seen.filter = (moderngl.NEAREST, moderngl.NEAREST)  # an integer texture is read exactly
        vbo = self.ctx.buffer(np.ascontiguousarray(source.vertices, np.float32).tobytes())
        program = self._program(C)
        vao = self.ctx.vertex_array(
            program,
            [(self._proxy, "3f", "in_proxy"), (vbo, "3f", "in_source")],
            index_buffer=self._ibo,
            index_element_size=4,
        )
        entry = {
            "capture": source.capture,  # held so that its id stays unique while cached
            "images": layers,
            "seen": seen,
            "seen_width": width,
            "vbo": vbo,
            "vao": vao,
            "program": program,
            "cameras": _camera_uniforms(cams),
        }
        self._cache.put(key, entry, images.nbytes + padded.nbytes + vbo.size)
        self.uploads += 1
        return entry

    @current
    def render_source(self, proxy: np.ndarray, view: Camera, source) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The proxy as ``view`` sees it, coloured from one source frame's cameras.

        Parameters
        ----------
        proxy : (V, 3) float
            The new frame's mesh, metres.
        view : Camera
            The viewpoint; the image is its size.
        source : SourceView
            The source frame (``texture.source_views``).

        Returns
        -------
        image : (H, W, 3) uint8
            The render (black where no camera colours it), as ``fvv.render_view``'s.
        coloured : (H, W) bool
            The pixels some camera coloured.
        covered : (H, W) bool
            The pixels the proxy covers.
        """
        return self._draw(self._write_proxy(proxy), view, source)

    def _draw(self, proxy: np.ndarray, view: Camera, source):
        self._pass(proxy, view, source, slot=0, depth_done=False)
        return self._read(view, 0)

    def _pass(self, proxy: np.ndarray, view: Camera, source, *, slot: int, depth_done: bool) -> None:
        """Queue one source's render into target ``slot`` (read by :meth:`_read`). With
        ``depth_done`` the proxy's depth from this view is in the shared depth buffer already
        (an earlier source of the same frame): only the colour is cleared."""
        entry = self._source(source)
        angle, trans = align_rigid_y(proxy, source.vertices)
        eye = rotation_y(angle) @ view.centre + trans
        prog = entry["program"]
        fbo = self._target(view.width, view.height, slot)
        fbo.use()
        self.ctx.enable(self.ctx.DEPTH_TEST)
        if depth_done:
            fbo.depth_mask = False  # glClear leaves a write-protected depth buffer alone
            fbo.clear(0.0, 0.0, 0.0, 0.0)
            fbo.depth_mask = True
        else:
            fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        write_matrix(prog, "mvp", view.gl_projection())
        prog["eye"].value = tuple(float(x) for x in eye)
        for name, data in entry["cameras"].items():
            prog[name].write(data)
        entry["images"].use(0)
        entry["seen"].use(1)
        prog["images"].value, prog["seen_by"].value = 0, 1
        prog["seen_width"].value = entry["seen_width"]
        # Depth first with a shader that does nothing, then colour only where the depth is
        # the nearest: the texturing runs once per pixel, not once per overlapping triangle.
        if not depth_done:
            self.ctx.depth_func = "<"
            fbo.color_mask = (False, False, False, False)
            write_matrix(self._cover, "mvp", view.gl_projection())
            self._cover_vao.render()
            fbo.color_mask = (True, True, True, True)
        self.ctx.depth_func = "<="
        entry["vao"].render()
        self.ctx.depth_func = "<"

    def _read(self, view: Camera, slot: int):
        return _split(self._target(view.width, view.height, slot).read(components=4, alignment=1), view)

    @current
    def depth(self, view: Camera) -> np.ndarray:
        """Camera depth of the last frame drawn at ``view``'s size.

        Parameters
        ----------
        view : Camera
            The camera of that frame (its default clipping planes, ``Camera.gl_projection``).

        Returns
        -------
        (H, W) float32
            Camera z of the proxy, metres; the far plane (100 m) where it does not cover.
        """
        near, far = 0.05, 100.0  # Camera.gl_projection's defaults, used by every pass here
        fbo = self._target(view.width, view.height, 0)
        raw = fbo.read(attachment=-1, components=1, dtype="f4", alignment=1)
        d = np.frombuffer(raw, np.float32).reshape(view.height, view.width)[::-1]
        ndc = 2.0 * d.astype(np.float64) - 1.0
        return (2.0 * far * near / ((far + near) - ndc * (far - near))).astype(np.float32)

    @current
    def coverage(self, proxy: np.ndarray, view: Camera) -> np.ndarray:
        """The pixels the proxy covers in ``view`` (for a frame with no source).

        Parameters
        ----------
        proxy : (V, 3) float
            Metres.
        view : Camera
            The viewpoint.

        Returns
        -------
        (H, W) bool
        """
        self._write_proxy(proxy)
        fbo = self._target(view.width, view.height)
        fbo.use()
        self.ctx.enable(self.ctx.DEPTH_TEST)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        write_matrix(self._cover, "mvp", view.gl_projection())
        self._cover_vao.render()
        return _split(fbo.read(components=4, alignment=1), view)[2]

    def _write_proxy(self, proxy: np.ndarray) -> np.ndarray:
        """Upload the proxy's drawn vertices; returns it as float32 (for the alignments)."""
        proxy = np.ascontiguousarray(proxy, np.float32)
        self._proxy.write(np.ascontiguousarray(proxy[: self._n]).tobytes())
        return proxy

    @current
    def frame(
        self, proxy: np.ndarray, view: Camera, sources: list, *, flow: bool = True
    ) -> tuple[np.ndarray, np.ndarray, list]:
        """One frame of 4D Video Textures, as ``texture.texture_frame`` returns it.

        Parameters
        ----------
        proxy : (V, 3) float
            The new frame's mesh, metres, with the texturer's connectivity.
        view : Camera
            The viewpoint.
        sources : list of SourceView
            The source frames and weights; those above 0 count.
        flow : bool
            Align the per-source renders by optical flow before blending.

        Returns
        -------
        image : (H, W, 3) uint8
            The frame (black where no source colours it).
        mask : (H, W) bool
            The pixels the proxy covers.
        renders : list of (H, W, 3) uint8
            The per-source renders before blending.
        """
        return self.collect(self.queue(proxy, view, sources), flow=flow)

    def stream(self, jobs, *, flow: bool = True) -> Iterator[tuple[np.ndarray, np.ndarray, list]]:
        """:meth:`frame` of many frames, each one's GL passes running while the previous one
        is aligned and blended on the CPU (and while the caller uses it).

        A software rasteriser's reads wait for everything queued, so the passes of frame i
        are queued (and flushed) before frame i - 1's CPU work and read after it.

        Parameters
        ----------
        jobs : iterable of (proxy, view, sources)
            :meth:`frame`'s arguments per frame.
        flow : bool
            As :meth:`frame`.

        Yields
        ------
        (image, mask, renders)
            :meth:`frame`'s result per frame, in order.
        """
        previous = None
        for proxy, view, sources in jobs:
            with self.ctx:
                live = self._submit(proxy, view, sources)
                flush()
            if previous is not None:
                yield self._finish(previous, flow)
            if live:
                with self.ctx:
                    previous = self._collect(view, live)
            else:
                previous = None
                yield self.frame(proxy, view, sources, flow=flow)
        if previous is not None:
            yield self._finish(previous, flow)

    @current
    def queue(self, proxy: np.ndarray, view: Camera, sources: list) -> tuple:
        """Start a :meth:`frame`'s GL passes and return at once (collect it with
        :meth:`collect`): CPU work done in between runs while they rasterise.

        Parameters
        ----------
        proxy, view, sources
            As :meth:`frame`.

        Returns
        -------
        tuple
            The pending frame, for :meth:`collect` (before the next ``queue``: the targets are
            reused).
        """
        live = self._submit(proxy, view, sources)
        flush()
        return proxy, view, sources, live

    @current
    def collect(self, pending: tuple, *, flow: bool = True) -> tuple[np.ndarray, np.ndarray, list]:
        """The frame :meth:`queue` started, as :meth:`frame` returns it.

        Parameters
        ----------
        pending : tuple
            What :meth:`queue` returned.
        flow : bool
            As :meth:`frame`.
        """
        proxy, view, sources, live = pending
        if not live:
            covered = self.coverage(proxy, view)
            return np.zeros(covered.shape + (3,), np.uint8), covered, []
        return self._finish(self._collect(view, live), flow)

    def _submit(self, proxy: np.ndarray, view: Camera, sources: list) -> list:
        """Queue the passes of a frame's sources with weight (slot i for source i); returns them."""
        live = [s for s in sources if s.weight > 0]
        if live:
            proxy = self._write_proxy(proxy)
            for i, s in enumerate(live):
                self._pass(proxy, view, s, slot=i, depth_done=i > 0)
        return live

    def _collect(self, view: Camera, live: list) -> tuple[list, list]:
        return live, [self._read(view, i) for i in range(len(live))]

    def _finish(self, collected: tuple[list, list], flow: bool) -> tuple[np.ndarray, np.ndarray, list]:
        from surfanim.appearance.fvv import blend_renders

        live, done = collected
        renders = [d[0] for d in done]
        image = blend_renders(
            renders,
            [s.weight for s in live],
            [d[1] for d in done],
            flow=flow,
            preset=self.preset,
            flow_size=self.flow_size,
        )
        return image, done[0][2], renders

    def release(self) -> None:
        """Release the OpenGL context (and with it every buffer and texture)."""
        self._cache.clear()
        self.ctx.release()


def _release_source(entry: dict) -> None:
    """Free the GPU objects of a source frame dropped from the cache."""
    for name in ("vao", "vbo", "images", "seen"):
        entry[name].release()


def _camera_uniforms(cameras: list[Camera]) -> dict[str, bytes]:
    """The fragment shader's per-camera uniform arrays, packed once per capture frame."""
    C = len(cameras)
    to_cam = np.zeros((C, 4, 4), np.float32)
    intrinsics, lens, extra = (np.zeros((C, 4), np.float32) for _ in range(3))
    for c, cam in enumerate(cameras):  # C cameras (tens), not pixels or vertices
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = cam.R, cam.t
        to_cam[c] = m.T  # GLSL reads matrices column by column
        d = (list(np.asarray(cam.dist, float)) + [0.0] * 5)[:5]
        intrinsics[c] = (cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2])
        lens[c] = d[:4]
        extra[c] = (d[4], cam.K[0, 1], cam.width, cam.height)
    centres = np.stack([cam.centre for cam in cameras]).astype(np.float32)
    out: dict[str, Any] = {
        "world_to_camera": to_cam.tobytes(),
        "intrinsics": intrinsics.tobytes(),
        "lens": lens.tobytes(),
        "extra": extra.tobytes(),
        # vec3 arrays are tightly packed in moderngl's write (std140 is not used for uniforms)
        "centres": centres.tobytes(),
    }
    return out


def _split(raw: bytes, view: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rgba = np.frombuffer(raw, np.uint8).reshape(view.height, view.width, 4)[::-1]
    alpha = rgba[..., 3]
    return np.ascontiguousarray(rgba[..., :3]), alpha > 191, alpha > 63
