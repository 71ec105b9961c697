"""The source frames every output frame of a concatenative synthesis shows.

4D Video Textures colour a new motion from the multi-view images of exactly the stored frames
it is made of; ``frame_sources`` lists them, per output frame, from the plan's segments and the
blend windows ``surfanim.synthesis.concat.concatenate`` reports.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from surfanim.data.records import FrameSource

if TYPE_CHECKING:
    from surfanim.graph.records import Segment
    from surfanim.synthesis.concat import TransitionBlend

__all__ = ["frame_sources"]


def frame_sources(
    segments: list[Segment], details: list[TransitionBlend], frames: dict[str, int] | None = None
) -> list[list[FrameSource]]:
    """Per output frame of a concatenative synthesis, the source frames it shows.

    Parameters
    ----------
    segments : list of Segment
        The plan's segments in play order (``sequence``, frames ``start`` to ``end`` included).
    details : list of TransitionBlend
        ``concatenate``'s per-transition details: the transition ``(source, m) -> (target,
        n)``, the blend half-length ``L_blend`` (frames), the ``output_frame`` of its centre and
        ``method`` (``"cut"`` has no window).
    frames : dict of str to int, optional
        Frame count of every sequence: a window frame beyond either clip shows the other
        side's frame (as ``concatenate`` stands it in), with both weights. Default: every
        window lies inside its clips.

    Returns
    -------
    list of list of FrameSource
        One list per output frame: the segment's frame with weight 1, and inside a blend
        window (output frames ``c + k``, ``k = -L + 1 .. L - 1``) both sources at ``m + k`` and
        ``n + k`` with weights ``1 - alpha`` and ``alpha = (k + L) / (2L)`` (see
        ``surfanim.synthesis.concat``); the window's end frames are the sources themselves.
    """
    out = []
    for seg in segments:
        out += [[FrameSource(seg.sequence, float(f), 1.0)] for f in range(seg.start, seg.end + 1)]
    for d in details:
        L, c, e = d.L_blend, d.output_frame, d.transition
        if d.method == "cut" or L <= 0:
            continue
        for kk in range(-L + 1, L):
            a = (kk + L) / (2 * L)
            src, tgt = (e.source, e.m + kk), (e.target, e.n + kk)
            if frames is not None and src[1] >= frames[e.source]:
                src = tgt
            if tgt[1] < 0:
                tgt = src
            out[c + kk] = [FrameSource(src[0], float(src[1]), 1 - a), FrameSource(tgt[0], float(tgt[1]), a)]
    return out
