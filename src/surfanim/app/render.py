"""``surfanim render``: a stored sequence to an MP4 video, or its free-viewpoint video."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from surfanim.errors import InputError

__all__ = ["RenderRequest", "RenderResult", "run_render"]


@dataclass(frozen=True)
class RenderRequest:
    """What to render and where; checked when made.

    Attributes
    ----------
    sequence : str
        The stored sequence.
    output : Path
        The video, an ``.mp4`` file.
    width, height : int
        Video size, pixels (with ``four_dvt`` the video is ``width`` square).
    camera : {"follow", "fixed", "orbit"} or path, optional
        The viewpoint (default follow; with ``four_dvt`` circling the character once).
    frames_dir : Path, optional
        Also write PNG frames here (surface videos).
    four_dvt : bool
        The free-viewpoint video from the sequence's multi-view capture instead.

    Raises
    ------
    InputError
        ``output`` is not an ``.mp4`` file.

    Examples
    --------
    >>> from surfanim.app import RenderRequest
    >>> RenderRequest("walk", "walk.avi")
    Traceback (most recent call last):
    ...
    surfanim.errors.InputError: walk.avi: output must be an .mp4 file
    """

    sequence: str
    output: Path
    width: int = 640
    height: int = 480
    camera: str | Path | None = None
    frames_dir: Path | None = None
    four_dvt: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "output", Path(self.output))
        if self.output.suffix.lower() != ".mp4":
            raise InputError(f"{self.output}: output must be an .mp4 file")


@dataclass(frozen=True)
class RenderResult:
    """What was rendered.

    Attributes
    ----------
    request : RenderRequest
        What was asked.
    frames : int
        Frames written.
    seconds : float
        Time the rendering took.
    frames_per_s : float
        Frames rendered per second.
    figures : dict
        Everything the renderer measured (the free-viewpoint video's sources, cameras, ...).
    """

    request: RenderRequest
    frames: int
    seconds: float
    frames_per_s: float
    figures: dict

    @property
    def kind(self) -> str:
        """``4dvt`` (free-viewpoint video) or ``surface``."""
        return "4dvt" if self.request.four_dvt else "surface"

    def to_json(self) -> dict:
        """Sequence, output, kind, size and the renderer's figures (``render --json``)."""
        rq = self.request
        height = rq.width if rq.four_dvt else rq.height
        head = {
            "sequence": rq.sequence,
            "output": str(rq.output),
            "kind": self.kind,
            "width": rq.width,
            "height": height,
        }
        if rq.four_dvt:
            return head | self.figures
        return head | {"frames": self.frames, "seconds": self.seconds, "frames_per_s": self.frames_per_s}


def run_render(store, request: RenderRequest, *, bar=None) -> RenderResult:
    """Render the request's stored sequence to its video.

    Parameters
    ----------
    store : Store
        The database.
    request : RenderRequest
        What to render and where.
    bar : callable, optional
        A progress-bar factory like ``surfanim.progress.bar`` (the default).

    Returns
    -------
    RenderResult

    Raises
    ------
    UnknownSequenceError
        The sequence is not stored.
    InputError
        With ``four_dvt``, a sequence without a capture.
    RenderError
        No OpenGL context or video writer; a size out of range.
    """
    rq = request
    store.require([rq.sequence], option="--sequence")
    if rq.four_dvt:
        from surfanim.appearance.texture import free_viewpoint_video

        stats = free_viewpoint_video(store, rq.sequence, rq.output, size=rq.width, camera=rq.camera)
        return RenderResult(rq, stats["frames"], stats["seconds"], stats["frames_per_s"], stats)
    from surfanim.render.video import render_sequence

    if bar is None:
        from surfanim.progress import bar
    seq = store.load_sequence(rq.sequence)
    with bar(seq.n_frames, "render") as step:
        stats = render_sequence(
            seq,
            rq.output,
            width=rq.width,
            height=rq.height,
            camera=str(rq.camera or "follow"),
            frames_dir=rq.frames_dir,
            progress=step,
        )
    return RenderResult(rq, stats["frames"], stats["seconds"], stats["fps"], stats)
