"""Rendering a sequence to an H.264 MP4 (and PNG frames)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from surfanim.errors import InputError, ParameterError, RenderError
from surfanim.files import check_output, clean_partials, partial_path
from surfanim.render.camera import CameraMode


class VideoWriter:
    """H.264 (yuv420p) MP4 through the ffmpeg binary that ships with imageio-ffmpeg.

    Written to a temporary file beside the target and renamed on :meth:`close`, so a failed
    render leaves no half-written video.

    Parameters
    ----------
    path : str or Path
        The MP4 to write; its folder is made if needed.
    width, height : int
        Frame size, pixels, both even (yuv420p).
    fps : float
        Frames per second.
    quality : int
        x264 constant rate factor (lower is better; 0 lossless, about 18 to 28 usual).

    Attributes
    ----------
    frames : int
        Frames written so far.

    Raises
    ------
    RenderError
        Where imageio-ffmpeg (the 'render' extra) is not installed.
    InputError
        Where the size is odd.
    """

    def __init__(self, path: str | Path, width: int, height: int, fps: float, *, quality: int = 20):
        try:
            import imageio_ffmpeg
        except ImportError:
            raise RenderError("video output needs the 'render' extra: pip install 'surfanim[render]'") from None
        if width % 2 or height % 2:
            raise InputError(f"video size must be even, got {width}x{height}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        clean_partials(self.path.parent)
        self._tmp = partial_path(self.path)
        # x264's "veryfast" preset: half the encoder's CPU of "fast" (7 against 15 ms a 640 x 480
        # frame, measured on the demo's renders) at the same CRF and the same file size; the
        # encoder shares the cores with the renderer.
        self._gen = imageio_ffmpeg.write_frames(
            str(self._tmp),
            (width, height),
            fps=fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            quality=None,
            macro_block_size=2,
            output_params=["-crf", str(quality), "-preset", "veryfast", "-movflags", "+faststart"],
            ffmpeg_log_level="error",
        )
        self._gen.send(None)
        self.frames = 0

    def write(self, image: np.ndarray) -> None:
        """Append one frame.

        Parameters
        ----------
        image : (height, width, 3) uint8
            RGB, rows top-down.
        """
        self._gen.send(np.ascontiguousarray(image))
        self.frames += 1

    def close(self) -> Path:
        """Finish the video and move it into place; returns its path."""
        self._gen.close()
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Stop writing and remove the partial file; nothing appears at the path."""
        try:
            self._gen.close()
        except Exception:  # ffmpeg may already be gone; we are cleaning up
            pass
        self._tmp.unlink(missing_ok=True)


def render_sequence(
    seq,
    out: str | Path | None,
    *,
    width: int = 640,
    height: int = 480,
    camera: CameraMode | str = "follow",
    frames_dir: str | Path | None = None,
    renderer=None,
    progress=None,
) -> dict:
    """Render ``seq`` to ``out`` (MP4) and/or PNG frames in ``frames_dir``.

    Both appear only when complete: the video and the frames folder are written beside their
    targets and moved into place at the end.

    Parameters
    ----------
    seq : MeshSequence
        Either layout; its colours or texture are drawn. The video runs at its fps.
    out : str or Path or None
        The MP4 to write; None: no video.
    width, height : int
        Image size, pixels (even for a video); ignored with ``renderer``, whose size is used.
    camera : {"follow", "fixed", "orbit"} or path
        The camera path (:func:`surfanim.render.camera.camera_path`), or a JSON camera path
        file (:func:`surfanim.render.camera.read_camera_path`).
    frames_dir : str or Path, optional
        A new or empty folder for ``frame_00000.png``, ... .
    renderer : OffscreenRenderer, optional
        Reused (and left open); by default one is made and released.
    progress : callable, optional
        ``progress(done, total)`` after each frame.

    Returns
    -------
    dict
        ``frames``, ``seconds`` spent rendering and ``fps``, the rendering speed (frames per
        second of wall time).

    Raises
    ------
    InputError
        An unknown ``camera``; ``frames_dir`` exists and is not an empty folder; an odd video
        size.
    RenderError
        No OpenGL context or video writer; an image size out of range.
    """
    import time

    from surfanim.render.gl import OffscreenRenderer

    if camera not in ("follow", "fixed", "orbit") and not str(camera).lower().endswith(".json"):
        raise ParameterError(f"camera must be follow, fixed, orbit or a .json camera path, not {camera!r}", "camera")
    if frames_dir is not None:
        check_output(Path(frames_dir), False, remedy="choose a new folder for the frames")
    own = renderer is None
    r = renderer or OffscreenRenderer(width, height)
    eyes, targets = _prepare(seq, r, camera)
    writer = VideoWriter(out, r.width, r.height, seq.fps) if out is not None else None
    frames_tmp = None
    if frames_dir is not None:
        frames_dir = Path(frames_dir)
        frames_tmp = _hidden_folder(frames_dir)
    start = time.perf_counter()
    try:
        _render_frames(r, seq, (eyes, targets), writer, frames_tmp, progress)
    finally:
        if own:
            r.release()
    elapsed = time.perf_counter() - start
    if writer is not None:
        writer.close()
    if frames_tmp is not None:
        assert frames_dir is not None
        if frames_dir.exists():
            frames_dir.rmdir()  # empty: checked before rendering
        os.replace(frames_tmp, frames_dir)
    return {"frames": seq.n_frames, "seconds": elapsed, "fps": seq.n_frames / elapsed if elapsed > 0 else float("inf")}


def _hidden_folder(frames_dir: Path) -> Path:
    """A new hidden folder beside ``frames_dir`` for its frames (stale ones cleaned away)."""
    frames_dir.parent.mkdir(parents=True, exist_ok=True)
    clean_partials(frames_dir.parent)
    frames_tmp = partial_path(frames_dir)
    frames_tmp.mkdir()
    return frames_tmp


def _render_frames(r, seq, cameras: tuple, writer, frames_tmp: Path | None, progress) -> None:
    """Every frame of ``seq`` rendered from ``cameras`` (eyes, targets) into the video
    ``writer`` and PNGs in ``frames_tmp``; on any failure both are discarded."""
    eyes, targets = cameras
    try:
        from PIL import Image

        for i, img in enumerate(r.stream(frame_job(seq, i, eyes[i], targets[i]) for i in range(seq.n_frames))):
            if writer is not None:
                writer.write(img)
            if frames_tmp is not None:
                Image.fromarray(img).save(frames_tmp / f"frame_{i:05d}.png", compress_level=1)
            if progress is not None:
                progress(i + 1, seq.n_frames)
    except BaseException:
        if writer is not None:
            writer.abort()
        if frames_tmp is not None:
            shutil.rmtree(frames_tmp, ignore_errors=True)
        raise


def _prepare(seq, renderer, camera):
    """Bind the sequence's texture and compute its camera path: eyes and targets ``(F, 3)``
    (a JSON camera path also sets the renderer's field of view)."""
    from surfanim.render.camera import resolve_camera

    renderer.set_texture(seq.texture)
    eyes, targets, fovy = resolve_camera(
        camera, seq.centroids(), seq.bounds(), aspect=renderer.width / renderer.height, fps=seq.fps, fovy=renderer.fovy
    )
    renderer.fovy = fovy
    return eyes, targets


def frame_job(seq, index: int, eye: np.ndarray, target: np.ndarray) -> dict:
    """:meth:`OffscreenRenderer.render`'s arguments for one frame of a sequence (for
    :meth:`OffscreenRenderer.stream`)."""
    return {
        "vertices": seq.frame_vertices(index),
        "faces": seq.frame_faces(index),
        "eye": eye,
        "target": target,
        "colors": seq.frame_colors(index),
        "uv": seq.uv,
        "uv_faces": seq.uv_faces,
    }


def render_frame(renderer, seq, index: int, eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """One frame of a sequence (either layout, its colours or texture) from a viewpoint.

    Parameters
    ----------
    renderer : OffscreenRenderer
        Draws the frame; the sequence's texture must already be set on it.
    seq : MeshSequence
        The sequence.
    index : int
        The frame.
    eye, target : (3,) float
        Camera position and the point it looks at, metres.

    Returns
    -------
    (H, W, 3) uint8
        The image, the renderer's size.
    """
    job = frame_job(seq, index, eye, target)
    return renderer.render(job.pop("vertices"), job.pop("faces"), job.pop("eye"), job.pop("target"), **job)


def render_stills(seq, frames, renderer, *, camera: CameraMode | str = "follow") -> list[np.ndarray]:
    """Frames ``frames`` of ``seq`` as seen by the camera path of the whole sequence.

    Sets the sequence's texture (or none) on ``renderer``.

    Parameters
    ----------
    seq : MeshSequence
        The sequence.
    frames : iterable of int
        The frames drawn.
    renderer : OffscreenRenderer
        Draws them.
    camera : {"follow", "fixed", "orbit"} or path
        The camera path (:func:`surfanim.render.camera.camera_path`), or a JSON camera path
        file (:func:`surfanim.render.camera.read_camera_path`).

    Returns
    -------
    list of (H, W, 3) uint8
        One image per frame, in order.
    """
    eyes, targets = _prepare(seq, renderer, camera)
    return [render_frame(renderer, seq, f, eyes[f], targets[f]) for f in frames]
