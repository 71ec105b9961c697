"""4D Video Textures for new motion (chapter Eq. 16.16, Casas et al. 2014).

``texture_frame`` renders one frame of a new motion - a proxy mesh with the sources' connectivity,
blended from source frames with weights - as it would look in the sources' own multi-view video:
each source with non-zero weight textures the proxy from its capture at its (time-warped)
frame, through vertex correspondence (``fvv.render_view``: the proxy's pixel is a point of a
triangle; the same point of the source frame is projected into the source's cameras), the
view's eye carried into the source frame's coordinates by the rigid ground alignment of the
proxy onto it; the renders are aligned by optical flow and blended by the weights
(``fvv.blend_renders``).

``texture_video`` does it for every frame of any new motion whose frames are described by
lists of ``FrameSource`` (source sequence, fractional frame, weight): each producer says which
frames its output shows (``surfanim.parametric.script.frame_sources`` for a controller run,
``surfanim.synthesis.sources.frame_sources`` for a concatenative synthesis). The video is
written to MP4 from a moving viewpoint.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from surfanim.appearance.cameras import Camera, look_at_camera
from surfanim.appearance.capture import Capture
from surfanim.appearance.fvv import blend_renders, render_view
from surfanim.blend.align import align_rigid_y
from surfanim.data.geometry import rotation_y
from surfanim.data.records import FrameSource
from surfanim.errors import InputError


@dataclass(frozen=True, eq=False)
class SourceView:
    """One source frame as 4D Video Textures read it: its captured frame's multi-view images.

    Made by ``source_views``; compared by identity (the fields are arrays). The images are
    read from the capture when first asked for (a renderer that keeps them uploaded does not
    ask again).

    Attributes
    ----------
    capture : Capture
        The source sequence's capture (its cameras).
    index : int
        The captured frame: index into the capture's F axis.
    vertices : (V, 3) float32
        The source's vertices at the captured frame, metres.
    visibility : (C, V) bool
        Which vertices each camera sees at that frame.
    weight : float
        The source's blend weight in the output frame.
    """

    capture: Capture
    index: int
    vertices: np.ndarray
    visibility: np.ndarray
    weight: float

    @functools.cached_property
    def images(self) -> np.ndarray:
        """(C, H, W, 3) uint8: that frame's image in each of the capture's cameras."""
        return np.asarray(self.capture.images[:, self.index])


def texture_frame(
    renderer,
    proxy: np.ndarray,
    faces: np.ndarray,
    view: Camera,
    sources: list[SourceView],
    *,
    flow: bool = True,
    k: int = 3,
) -> tuple[np.ndarray, np.ndarray, list]:
    """One frame of 4D Video Textures: the proxy seen by ``view``, coloured from its sources.

    Where more than one source has a non-zero weight, their renders run in parallel threads.

    Parameters
    ----------
    renderer : ViewRenderer
        Draws the proxy's triangle/barycentric map.
    proxy : (V, 3) float32
        The new frame's mesh, metres, with the sources' connectivity.
    faces : (T, 3) int
        That connectivity.
    view : Camera
        The viewpoint; the image is its size.
    sources : list of SourceView
        The source frames and their weights (``source_views``); weights above 0 count.
    flow : bool
        Align the per-source renders by optical flow before blending.
    k : int
        Capture cameras blended per pixel, at most.

    Returns
    -------
    image : (H, W, 3) uint8
        The frame (black where no source colours it).
    mask : (H, W) bool
        The pixels the proxy covers.
    renders : list of (H, W, 3) uint8
        The per-source renders before blending, one per source with weight above 0 (for
        pictures of the alignment).
    """
    tri, bary = renderer.barycentric(proxy, faces, view)
    live = [s for s in sources if s.weight > 0]

    def one(source: SourceView):
        angle, trans = align_rigid_y(proxy, source.vertices)
        eye = rotation_y(angle) @ view.centre + trans
        return render_view(
            tri, bary, faces, source.vertices, eye, source.capture.cameras, source.images, source.visibility, k=k
        )

    # The sources' renders are independent and numpy releases the GIL in their big gathers.
    if len(live) > 1:
        done = list(_pool().map(one, live))
    else:
        done = [one(s) for s in live]
    renders, masks, weights = [r for r, _ in done], [m for _, m in done], [s.weight for s in live]
    if not renders:
        return np.zeros(tri.shape + (3,), np.uint8), tri >= 0, []
    return blend_renders(renders, weights, masks, flow=flow), tri >= 0, renders


_POOL = None


def _pool():
    global _POOL
    if _POOL is None:
        import os
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=min(4, os.cpu_count() or 1), thread_name_prefix="surfanim-4dvt")
    return _POOL


def source_views(
    captures: dict, sequences: dict, names: list[str], frames: np.ndarray, weights: np.ndarray
) -> list[SourceView]:
    """The ``sources`` argument of ``texture_frame`` for motions ``names`` shown at (fractional)
    ``frames`` with ``weights``: each at its nearest captured frame.

    Parameters
    ----------
    captures : dict
        Name -> ``Capture``.
    sequences : dict
        Name -> MeshSequence (4D video) the captures are of.
    names : list of str
        The motions shown.
    frames : (N,) float
        Their (fractional) frames.
    weights : (N,) float
        Their weights; those not above 0 are left out.

    Returns
    -------
    list of SourceView
        One per motion with weight above 0, in order.
    """
    out = []
    for name, f, w in zip(names, frames, weights, strict=False):
        if w <= 0:
            continue
        cap = captures[name]
        j = cap.frame_index(int(round(f)))
        captured = int(cap.frames[j])
        out.append(SourceView(cap, j, sequences[name].vertices[captured], cap.visibility[j], float(w)))
    return out


def follow_view(
    proxy: np.ndarray,
    heading: float,
    *,
    size: int = 512,
    distance: float = 3.6,
    azimuth_deg: float = 35.0,
    fovy_deg: float = 40.0,
) -> Camera:
    """A camera at ``distance`` from the proxy, ``azimuth_deg`` off its heading, looking at it.

    The eye is 1.35 m above the ground and looks at a point 0.85 m above the proxy's
    centroid's ground position.

    Parameters
    ----------
    proxy : (V, 3) float
        The mesh followed, metres.
    heading : float
        The proxy's heading, radians about +y (0: facing +z).
    size : int
        Square image size, pixels.
    distance : float
        Horizontal distance from the centroid, metres.
    azimuth_deg : float
        Angle of the camera about +y from the heading, degrees.
    fovy_deg : float
        Vertical field of view, degrees.

    Returns
    -------
    Camera
        Named ``"view"``.
    """
    c = proxy.mean(0)
    a = heading + np.radians(azimuth_deg)
    eye = np.array([c[0] + distance * np.sin(a), 1.35, c[2] + distance * np.cos(a)])
    target = np.array([c[0], 0.85, c[2]])
    return look_at_camera("view", eye, target, width=size, height=size, fovy_deg=fovy_deg)


def camera_views(vertices: np.ndarray, camera, *, size: int, fps: float) -> list[Camera]:
    """One camera per frame of a motion for a ``--camera`` option (the modes of
    :func:`surfanim.render.camera.camera_path`, or a JSON camera path), square images.

    Parameters
    ----------
    vertices : (F, V, 3) float
        The motion, metres.
    camera : {"follow", "fixed", "orbit"} or path
        As ``--camera``.
    size : int
        Square image size, pixels.
    fps : float
        Frames per second.

    Returns
    -------
    list of Camera
        F cameras named ``"view"``.
    """
    from surfanim.render.camera import resolve_camera

    v = np.asarray(vertices)
    centroids = v.mean(axis=1, dtype=np.float64)
    bounds = np.stack([v.min(axis=(0, 1)), v.max(axis=(0, 1))]).astype(np.float64)
    eyes, targets, fovy = resolve_camera(camera, centroids, bounds, aspect=1.0, fps=fps)
    return [
        look_at_camera("view", e, t, width=size, height=size, fovy_deg=fovy) for e, t in zip(eyes, targets, strict=True)
    ]


def frames_needed(per_frame: list[list[FrameSource]]) -> dict:
    """Per source sequence, the frames some output frame shows (what its capture must hold).

    Parameters
    ----------
    per_frame : list of list of FrameSource
        Per output frame, the source frames it shows; those with weight 0 are left out.

    Returns
    -------
    dict
        Sequence name -> sorted list of int frames (fractional frames rounded).
    """
    need: dict = {}
    for srcs in per_frame:
        for s in srcs:
            if s.weight > 0:
                need.setdefault(s.sequence, set()).add(int(round(s.frame)))
    return {n: sorted(f) for n, f in need.items()}


#: How 4D Video Textures are drawn: "gl", one shader pass per source
#: (``surfanim.appearance.projective``), or "reference", the numpy gathers of ``fvv.render_view``
#: the GL pass is tested against.
Method = Literal["gl", "reference"]


def _make_renderer(method: Method, faces: np.ndarray, captures) -> Any:
    """The renderer ``draw`` functions get: a ``ProjectiveTexturer`` for "gl" (unless a capture
    has more cameras than its shader takes), else a ``ViewRenderer``."""
    from surfanim.appearance.projective import MAX_CAMERAS, ProjectiveTexturer
    from surfanim.appearance.views import ViewRenderer

    if method not in ("gl", "reference"):
        raise InputError(f"4D Video Textures method {method!r}: choose 'gl' or 'reference'")
    if method == "gl" and all(len(c.cameras) <= MAX_CAMERAS for c in captures):
        return ProjectiveTexturer(faces)
    return ViewRenderer()


def _write_video(out, size: int, fps: float, n: int, draw, progress=None, *, make, stream=None) -> dict:
    """An MP4 of ``n`` frames, frame i drawn by ``draw(renderer, i) -> (image, mask)`` on the
    studio backdrop, the renderer made by ``make()`` (:func:`_make_renderer`); where
    ``stream(renderer)`` gives an iterator of the frames instead (a renderer that overlaps
    them), it is used. Returns timing figures and the ``method`` used. The renderer and the
    file are released and the partial video removed on any failure."""
    import time

    from surfanim.appearance.projective import ProjectiveTexturer
    from surfanim.render.video import VideoWriter

    renderer = make()
    method = "gl" if isinstance(renderer, ProjectiveTexturer) else "reference"
    writer = VideoWriter(out, size, size, fps)
    t0 = time.perf_counter()
    try:
        frames = stream(renderer) if stream is not None else None
        if frames is None:
            frames = (draw(renderer, i) for i in range(n))
        for i, (image, mask) in enumerate(frames):
            writer.write(on_backdrop(image, mask))
            if progress is not None:
                progress(i + 1, n)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    finally:
        renderer.release()
    seconds = time.perf_counter() - t0
    return {"frames": n, "seconds": seconds, "frames_per_s": n / seconds, "method": method}


def texture_video(
    vertices: np.ndarray,
    faces: np.ndarray,
    per_frame: list[list[FrameSource]],
    captures: dict,
    sequences: dict,
    out,
    *,
    size: int = 512,
    fps: float = 25.0,
    headings=None,
    flow: bool = True,
    camera=None,
    method: Method = "gl",
    progress=None,
) -> dict:
    """4D Video Textures of a new motion, as an MP4 from a viewpoint that follows it.

    The viewpoint (:func:`follow_view`) follows the character and swings around it, between
    35 +- 40 degrees off its heading, unless ``camera`` says otherwise. The character is drawn
    over a plain studio grey.

    Parameters
    ----------
    vertices : (F, V, 3) float32
        The new motion, metres, with the sources' connectivity.
    faces : (T, 3) int
        That connectivity.
    per_frame : list of list of FrameSource
        F entries: the source frames each output frame shows.
    captures : dict
        Name -> ``Capture`` of every source sequence shown (``captures_for``).
    sequences : dict
        Name -> MeshSequence (4D video) the captures are of.
    out : str or Path
        The MP4 to write; nothing is left there on failure.
    size : int
        Square image size, pixels (even).
    fps : float
        Frames per second of the video.
    headings : (F,) float, optional
        The character's heading per frame, radians about +y; default 0.
    flow : bool
        Align the per-source renders by optical flow.
    camera : {"follow", "fixed", "orbit"} or path, optional
        The viewpoint as ``render --camera`` takes it (:func:`camera_views`); default the
        swinging follow view above.
    method : {"gl", "reference"}
        One shader pass per source (default; the reference where a capture has more than
        ``projective.MAX_CAMERAS`` cameras) or the numpy reference (:func:`texture_frame`).
    progress : callable, optional
        ``progress(done, total)`` after each frame.

    Returns
    -------
    dict
        ``frames``, ``seconds`` (wall time), ``frames_per_s`` and ``method`` (the one used).

    Raises
    ------
    RenderError
        No OpenGL context, or no video writer (the 'render' extra).
    InputError
        ``size`` is odd.
    """

    chosen = None if camera is None else camera_views(vertices, camera, size=size, fps=fps)
    jobs = _TextureJobs(vertices, faces, per_frame, captures, sequences, headings, chosen, size, flow)
    make = functools.partial(_make_renderer, method, faces, list(captures.values()))
    return _write_video(out, size, fps, len(per_frame), jobs.draw, progress, make=make, stream=jobs.stream)


@dataclass(frozen=True)
class _TextureJobs:
    """The frames of :func:`texture_video` (its arguments, the views chosen from ``camera``):
    each frame's proxy, viewpoint and source views, drawn one at a time or streamed."""

    vertices: np.ndarray
    faces: np.ndarray
    per_frame: list[list[FrameSource]]
    captures: dict
    sequences: dict
    headings: Any
    chosen: Any
    size: int
    flow: bool

    def job(self, f: int):
        """Frame ``f``'s proxy mesh, viewpoint and source views."""
        srcs, proxy = self.per_frame[f], self.vertices[f]
        views = source_views(
            self.captures,
            self.sequences,
            [s.sequence for s in srcs],
            np.array([s.frame for s in srcs]),
            np.array([s.weight for s in srcs]),
        )
        heading = 0.0 if self.headings is None else float(self.headings[f])
        if self.chosen is not None:
            view = self.chosen[f]
        else:
            view = follow_view(proxy, heading, size=self.size, azimuth_deg=35.0 + 40.0 * np.sin(f / 90.0))
        return proxy, view, views

    def draw(self, renderer, f: int):
        """Frame ``f``'s image and mask."""
        proxy, view, views = self.job(f)
        image, mask, _ = texture_frame(renderer, proxy, self.faces, view, views, flow=self.flow)
        return image, mask

    def stream(self, renderer):
        """Every frame's image and mask from the shader's stream, or None where ``renderer``
        does not stream."""
        from surfanim.appearance.projective import ProjectiveTexturer

        if not isinstance(renderer, ProjectiveTexturer):
            return None
        jobs = (self.job(f) for f in range(len(self.per_frame)))
        return ((image, mask) for image, mask, _ in renderer.stream(jobs, flow=self.flow))


def write_4dvt(
    folder,
    vertices: np.ndarray,
    faces: np.ndarray,
    per_frame: list[list[FrameSource]],
    captures: dict,
    sequences: dict,
    *,
    size: int,
    fps: float,
    bar,
    headings=None,
    camera=None,
) -> dict:
    """``animation_4dvt.mp4`` in an output folder (:func:`texture_video`), with a progress bar.

    Parameters
    ----------
    folder : Path
        The result folder being assembled.
    vertices, faces, per_frame, captures, sequences, size, fps, headings, camera
        As for :func:`texture_video` (``size`` and ``fps`` without defaults here).
    bar : callable
        Progress-bar factory, ``bar(total, desc)`` (:func:`surfanim.progress.bar`).

    Returns
    -------
    dict
        The report's entry: :func:`texture_video`'s figures, ``size`` and the sorted
        ``sources`` captured.

    Raises
    ------
    RenderError, InputError
        As :func:`texture_video`.
    """
    with bar(len(per_frame), "4D video textures") as step:
        figures = texture_video(
            vertices,
            faces,
            per_frame,
            captures,
            sequences,
            folder / "animation_4dvt.mp4",
            size=size,
            fps=fps,
            headings=headings,
            camera=camera,
            progress=step,
        )
    return {**figures, "size": size, "sources": sorted(captures), "camera": camera or "swinging follow"}


def captures_for(
    store,
    need: dict,
    sequences: dict,
    *,
    size: int = 384,
    bar=None,
    log=None,
    make_missing: Callable[..., dict] | None = None,
    makes: Callable[[Any], bool] | None = None,
) -> dict:
    """The multi-view captures ``need`` calls for: the stored ones, and for textured sequences
    without one a new capture of exactly the frames needed, made by ``make_missing``.

    Parameters
    ----------
    store : Store
        Where the captures are (and new ones go).
    need : dict
        Name -> sorted frame indices (``frames_needed``).
    sequences : dict
        Name -> MeshSequence of ``store``, every name of ``need`` included.
    size : int
        Square image size (pixels) of new captures.
    bar : callable, optional
        Progress-bar factory for new captures.
    log : callable, optional
        ``log(message)`` before new captures are made.
    make_missing : callable, optional
        ``make_missing(store, names, *, size, frames, sequences, bar) -> {name: Capture}``
        captures (and stores) textured sequences that have none, such as
        ``surfanim.studio.capture.studio_capture``. Without it every sequence needs a stored
        capture.
    makes : callable, optional
        ``makes(sequence) -> bool``: which sequences ``make_missing`` may capture (default:
        every textured one), e.g. ``surfanim.studio.capture.is_studio``; the others need a
        stored capture.

    Returns
    -------
    dict
        Name -> ``Capture`` for every name of ``need``.

    Raises
    ------
    InputError
        Where a sequence has no capture and none can be made (no texture, or no
        ``make_missing``).
    """
    from surfanim.appearance.capture import load_capture

    captures, missing = {}, []
    for name in need:
        cap = load_capture(store, name)
        if cap is None:
            missing.append(name)
        else:
            captures[name] = cap
    how = (
        "attach its camera images with `surfanim ingest SRC -o DB --replace --views DIR --calibration cameras.json`"
        "{or_render}"
    )
    unmade = [n for n in missing if make_missing is None or (makes is not None and not makes(sequences[n]))]
    untextured = [n for n in missing if sequences[n].texture is None or sequences[n].uv is None]
    if untextured or unmade:
        n = (untextured or unmade)[0]
        textured = n not in untextured
        or_render = f", or render a synthetic one from its texture with `surfanim capture DB --sequences {n}`"
        raise InputError(
            f"--4dvt: {n} has no multi-view capture: " + how.format(or_render=or_render if textured else "")
        )
    if missing:
        assert make_missing is not None
        if log:
            log(f"capturing {', '.join(missing)} (the frames shown)")
        captures.update(
            make_missing(store, missing, size=size, frames={n: need[n] for n in missing}, sequences=sequences, bar=bar)
        )
    return captures


#: The plain studio grey behind the textured character in 4D Video Texture images.
BACKDROP = (205, 207, 212)


def on_backdrop(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The character (``image`` where ``mask``) over :data:`BACKDROP` instead of black.

    Parameters
    ----------
    image : (H, W, 3) uint8
    mask : (H, W) bool

    Returns
    -------
    (H, W, 3) uint8
    """
    out = np.empty_like(image)
    out[:] = BACKDROP
    out[mask] = image[mask]
    return out


def texture_sequence(
    seq,
    capture,
    out,
    *,
    size: int = 512,
    fps: float | None = None,
    camera=None,
    method: Method = "gl",
    progress=None,
) -> dict:
    """Free-viewpoint video of a captured sequence, coloured from its own cameras.

    Every captured frame is rendered from a viewpoint that follows the performer and circles
    it once over the video, over a plain studio grey.

    Parameters
    ----------
    seq : MeshSequence
        The captured sequence (4D video).
    capture : Capture
        Its multi-view capture.
    out : str or Path
        The MP4 to write; nothing is left there on failure.
    size : int
        Square image size, pixels (even).
    fps : float, optional
        Frames per second of the video; default the sequence's.
    camera : {"follow", "fixed", "orbit"} or path, optional
        The viewpoint as ``render --camera`` takes it (:func:`camera_views`); default a
        camera circling the character once.
    method : {"gl", "reference"}
        As :func:`texture_video`.
    progress : callable, optional
        As :func:`texture_video`.

    Returns
    -------
    dict
        :func:`texture_video`'s figures.

    Raises
    ------
    RenderError, InputError
        As :func:`texture_video`: no OpenGL context or video writer; ``size`` is odd.
    """
    frames = [int(f) for f in capture.frames]

    chosen = None if camera is None else camera_views(seq.vertices[frames], camera, size=size, fps=fps or seq.fps)

    def draw(renderer, j):
        v = seq.vertices[frames[j]]
        if chosen is not None:
            view = chosen[j]
        else:
            view = follow_view(v, 0.0, size=size, azimuth_deg=360.0 * j / max(len(frames), 1))
        if isinstance(renderer, ProjectiveTexturer):
            # The frame is its own source: the view's eye needs no carrying over.
            own = SourceView(capture, j, v, capture.visibility[j], 1.0)
            image, coloured, _ = renderer.render_source(v, view, own)
            return image, coloured
        images, vis, _ = capture.views(frames[j])
        tri, bary = renderer.barycentric(v, seq.faces, view)
        return render_view(tri, bary, seq.faces, v, view.centre, capture.cameras, images, vis)

    from surfanim.appearance.projective import ProjectiveTexturer

    make = functools.partial(_make_renderer, method, seq.faces, [capture])
    return _write_video(out, size, fps or seq.fps, len(frames), draw, progress, make=make)


def free_viewpoint_video(store, name: str, out, *, size: int = 512, camera=None, bar=None) -> dict:
    """``surfanim render --4dvt``: the free-viewpoint video of stored sequence ``name`` from its
    multi-view capture (:func:`texture_sequence`), written to ``out`` (MP4).

    Parameters
    ----------
    store : Store
        Holds sequence ``name`` and its capture.
    name : str
        The sequence.
    out, size : str or Path, int
        As :func:`texture_sequence`.
    camera : {"follow", "fixed", "orbit"} or path, optional
        As :func:`texture_sequence`.
    bar : callable, optional
        Progress-bar factory, ``bar(total, desc)``; default :func:`surfanim.progress.bar`.

    Returns
    -------
    dict
        :func:`texture_sequence`'s figures.

    Raises
    ------
    UnknownSequenceError
        ``name`` is not in the store.
    InputError
        The sequence has no multi-view capture, or ``size`` is odd.
    StoreError
        The sequence cannot be read.
    RenderError
        No OpenGL context, or no video writer.
    """
    from surfanim.appearance.capture import load_capture

    if bar is None:
        from surfanim.progress import bar
    store.require([name], option="--sequence")
    capture = load_capture(store, name)
    if capture is None:
        raise InputError(
            f"{name}: no multi-view capture in {store.path} (surfanim capture, or ingest --views --calibration)"
        )
    seq = store.load_sequence(name)
    with bar(len(capture.frames), "free-viewpoint") as step:
        return texture_sequence(seq, capture, out, size=size, camera=camera, progress=step)
