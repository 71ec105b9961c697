"""4D Video Textures for new motion (chapter Eq. 16.16, Casas et al. 2014).

``texture_frame`` renders one frame of a new motion - a proxy mesh with the sources' connectivity,
blended from source frames with weights - as it would look in the sources' own multi-view video:
each source with non-zero weight textures the proxy from its capture at its (time-warped)
frame, through vertex correspondence (``fvv.render_view``: the proxy's pixel is a point of a
triangle; the same point of the source frame is projected into the source's cameras), the
view's eye carried into the source frame's coordinates by the rigid ground alignment of the
proxy onto it; the renders are aligned by optical flow and blended by the weights
(``fvv.blend_renders``).

``texture_video`` does it for every frame of a controller run (``run_sources``) or a
concatenative synthesis (``synthesis_sources``): any new motion whose frames are described by
(source, frame, weight) lists, written to MP4 from a moving viewpoint.
"""

from __future__ import annotations

import numpy as np

from surfanim.appearance.cameras import Camera, look_at_camera
from surfanim.appearance.fvv import blend_renders, render_view
from surfanim.blend.align import align_rigid_y
from surfanim.data.geometry import rotation_y


def texture_frame(renderer, proxy: np.ndarray, faces: np.ndarray, view: Camera, sources: list[tuple], *,
                  flow: bool = True, k: int = 3) -> tuple[np.ndarray, np.ndarray, list]:
    """Image ``(H, W, 3) uint8`` and mask of the proxy seen by ``view``; ``sources`` lists
    ``(capture, source_vertices (V, 3), captured_frame_images, visibility, weight)``: see
    ``source_views``. Also returns the per-source renders (for pictures of the alignment)."""
    tri, bary = renderer.barycentric(proxy, faces, view)
    live = [s for s in sources if s[4] > 0]

    def one(source):
        capture, vertices, images, visibility, _ = source
        angle, trans = align_rigid_y(proxy, vertices)
        eye = rotation_y(angle) @ view.centre + trans
        return render_view(tri, bary, faces, vertices, eye, capture.cameras, images, visibility, k=k)

    # The sources' renders are independent and numpy releases the GIL in their big gathers.
    if len(live) > 1:
        done = list(_pool().map(one, live))
    else:
        done = [one(s) for s in live]
    renders, masks, weights = [r for r, _ in done], [m for _, m in done], [s[4] for s in live]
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


def source_views(captures: dict, sequences: dict, names: list[str], frames: np.ndarray, weights: np.ndarray) -> list:
    """The ``sources`` argument of ``texture_frame`` for motions ``names`` shown at (fractional)
    ``frames`` with ``weights``: each at its nearest captured frame."""
    out = []
    for name, f, w in zip(names, frames, weights):
        if w <= 0:
            continue
        cap = captures[name]
        images, vis, captured = cap.views(int(round(f)))
        out.append((cap, sequences[name].vertices[captured], images, vis, float(w)))
    return out


def follow_view(proxy: np.ndarray, heading: float, *, size: int = 512, distance: float = 3.6, azimuth_deg: float = 35.0,
                fovy_deg: float = 40.0) -> Camera:
    """A camera at ``distance`` from the proxy, ``azimuth_deg`` off its heading, looking at it."""
    c = proxy.mean(0)
    a = heading + np.radians(azimuth_deg)
    eye = np.array([c[0] + distance * np.sin(a), 1.35, c[2] + distance * np.cos(a)])
    target = np.array([c[0], 0.85, c[2]])
    return look_at_camera("view", eye, target, width=size, height=size, fovy_deg=fovy_deg)


def run_sources(graph, status: list[dict]) -> list[list[tuple]]:
    """Per frame of a controller run, the (source, fractional frame, weight) it shows."""
    out = []
    for st in status:
        sp = graph.spaces[st["node"]]
        out.append([(n, float(f), float(w)) for n, f, w in zip(sp.spec.sources, sp.frames_at(st["k"]), sp.weights(st["u"]))
                    if w > 0])
    return out


def synthesis_sources(segments: list, details: list) -> list[list[tuple]]:
    """Per output frame of a concatenative synthesis, the (source, frame, weight) it shows:
    the segment's frame, and inside a blend window both sources with alpha (see
    ``surfanim.synthesis.concat``).

    Parameters
    ----------
    segments : list of Segment
        The plan's, in play order.
    details : list of TransitionBlend
        As ``concatenate`` returns them.
    """
    out = []
    for seg in segments:
        out += [[(seg.sequence, float(f), 1.0)] for f in range(seg.start, seg.end + 1)]
    for d in details:
        L, c, e = d.L_blend, d.output_frame, d.transition
        if d.method == "cut" or L <= 0:
            continue
        for kk in range(-L + 1, L):
            a = (kk + L) / (2 * L)
            out[c + kk] = [(e.source, float(e.m + kk), 1 - a), (e.target, float(e.n + kk), a)]
    return out


def frames_needed(per_frame: list[list[tuple]]) -> dict:
    """Per source sequence, the frames some output frame shows (what its capture must hold)."""
    need: dict = {}
    for srcs in per_frame:
        for name, f, w in srcs:
            if w > 0:
                need.setdefault(name, set()).add(int(round(f)))
    return {n: sorted(f) for n, f in need.items()}


def _write_video(out, size: int, fps: float, n: int, draw, progress=None) -> dict:
    """An MP4 of ``n`` frames, frame i drawn by ``draw(renderer, i) -> (image, mask)`` on the
    studio backdrop; returns timing figures. The renderer and the file are released and the
    partial video removed on any failure."""
    import time

    from surfanim.appearance.views import ViewRenderer
    from surfanim.render.video import VideoWriter

    renderer = ViewRenderer()
    writer = VideoWriter(out, size, size, fps)
    t0 = time.perf_counter()
    try:
        for i in range(n):
            writer.write(_on_backdrop(*draw(renderer, i)))
            if progress is not None:
                progress(i + 1, n)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    finally:
        renderer.release()
    seconds = time.perf_counter() - t0
    return {"frames": n, "seconds": seconds, "frames_per_s": n / seconds}


def texture_video(vertices: np.ndarray, faces: np.ndarray, per_frame: list[list[tuple]], captures: dict,
                  sequences: dict, out, *, size: int = 512, fps: float = 25.0, headings=None, flow: bool = True,
                  progress=None) -> dict:
    """4D Video Textures of a new motion (``vertices (F, V, 3)``, each frame showing the
    sources ``per_frame[f]``) from a viewpoint that follows the character and swings around it,
    written to ``out`` (MP4). Returns timing figures."""

    def draw(renderer, f):
        srcs, proxy = per_frame[f], vertices[f]
        views = source_views(captures, sequences, [n for n, _, _ in srcs], np.array([fr for _, fr, _ in srcs]),
                             np.array([w for _, _, w in srcs]))
        heading = 0.0 if headings is None else float(headings[f])
        view = follow_view(proxy, heading, size=size, azimuth_deg=35.0 + 40.0 * np.sin(f / 90.0))
        image, mask, _ = texture_frame(renderer, proxy, faces, view, views, flow=flow)
        return image, mask

    return _write_video(out, size, fps, len(per_frame), draw, progress)


def write_4dvt(folder, vertices: np.ndarray, faces: np.ndarray, per_frame: list[list[tuple]], captures: dict,
               sequences: dict, *, size: int, fps: float, bar, headings=None) -> dict:
    """``animation_4dvt.mp4`` in an output folder, with a progress bar; the report's entry."""
    with bar(len(per_frame), "4D video textures") as step:
        figures = texture_video(vertices, faces, per_frame, captures, sequences, folder / "animation_4dvt.mp4",
                                size=size, fps=fps, headings=headings, progress=step)
    return {**figures, "size": size, "sources": sorted(captures)}


def captures_for(store, need: dict, sequences: dict, *, size: int = 384, bar=None, log=None) -> dict:
    """The multi-view captures ``need`` (name -> frames) calls for: the stored ones, and for
    textured sequences without one (the studio) a new capture of exactly those frames."""
    from surfanim.appearance.capture import load_capture, studio_capture
    from surfanim.errors import InputError

    captures, missing = {}, []
    for name in need:
        cap = load_capture(store, name)
        if cap is None:
            missing.append(name)
        else:
            captures[name] = cap
    untextured = [n for n in missing if sequences[n].texture is None or sequences[n].uv is None]
    if untextured:
        raise InputError(f"--4dvt: {untextured[0]} has no multi-view capture (ingest --views --calibration) and no "
                         "texture to capture one from")
    if missing:
        if log:
            log(f"capturing {', '.join(missing)} (the frames shown)")
        captures.update(studio_capture(store, missing, size=size, frames={n: need[n] for n in missing},
                                       sequences=sequences, bar=bar))
    return captures


def _on_backdrop(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The character over a plain studio grey instead of black."""
    out = np.empty_like(image)
    out[:] = (205, 207, 212)
    out[mask] = image[mask]
    return out


def texture_sequence(seq, capture, out, *, size: int = 512, fps: float | None = None, progress=None) -> dict:
    """Free-viewpoint video of a captured sequence: every captured frame rendered from a
    viewpoint that follows the performer and circles it, coloured from its own cameras."""
    frames = [int(f) for f in capture.frames]

    def draw(renderer, j):
        v = seq.vertices[frames[j]]
        images, vis, _ = capture.views(frames[j])
        view = follow_view(v, 0.0, size=size, azimuth_deg=360.0 * j / max(len(frames), 1))
        tri, bary = renderer.barycentric(v, seq.faces, view)
        return render_view(tri, bary, seq.faces, v, view.centre, capture.cameras, images, vis)

    return _write_video(out, size, fps or seq.fps, len(frames), draw, progress)
