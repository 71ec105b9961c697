"""One frame rate per database: finding it, and resampling 4D video to it.

Transitions, synthesis and the interactive character step whole frames of one clock, so a
5 fps capture beside 25 fps ones would play five times too fast. ``surfanim ingest`` resamples
4D video to the database's rate (linear interpolation of each vertex in time, which consistent
topology allows) and refuses 3D video of another rate, whose frames share no vertices to
interpolate; everything that combines sequences checks :func:`common_rate`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from surfanim.errors import FrameRateMismatchError

#: Rates this close (relative) are one rate.
RATE_RTOL = 1e-6


def same_rate(a: float, b: float) -> bool:
    """Whether two frame rates are one (within ``RATE_RTOL``)."""
    return abs(a - b) <= RATE_RTOL * max(abs(a), abs(b))


def common_rate(rates: Mapping[str, float], what: str = "the database") -> float | None:
    """The one frame rate of ``rates``, or a one-line error naming two that differ.

    Parameters
    ----------
    rates : mapping of str to float
        Sequence name -> frames per second.
    what : str
        What holds them, for the message.

    Returns
    -------
    float or None
        The rate (the first sequence's); None when ``rates`` is empty.

    Raises
    ------
    FrameRateMismatchError
        Two sequences have different rates.
    """
    items = list(rates.items())
    if not items:
        return None
    first, fps = items[0]
    for name, other in items[1:]:
        if not same_rate(fps, other):
            raise FrameRateMismatchError(
                f"{what}: frame rates differ, {first!r} at {fps:g} fps and {name!r} at {other:g} fps, and what "
                "combines sequences plays one clock: re-ingest one of them with surfanim ingest --replace, which "
                "resamples 4D video to the database's rate"
            )
    return float(fps)


def resample_times(n_frames: int, fps: float, rate: float) -> np.ndarray:
    """Source frame positions (fractional) of a ``fps`` sequence sampled at ``rate``.

    Parameters
    ----------
    n_frames : int
        Frames of the source, at least 1.
    fps, rate : float
        The source's and the target's frames per second.

    Returns
    -------
    (K,) float64
        ``k * fps / rate`` for every ``k`` that stays within the source's ``n_frames - 1``
        frame intervals (its duration is kept to within one target frame).
    """
    last = (n_frames - 1) * rate / fps
    return np.arange(int(np.floor(last + 1e-9)) + 1) * (fps / rate)


def resample(seq, rate: float):
    """4D video ``seq`` at frame rate ``rate``, each vertex interpolated linearly in time.

    Parameters
    ----------
    seq : MeshSequence
        4D video (one connectivity); any rate.
    rate : float
        The target frames per second.

    Returns
    -------
    MeshSequence
        ``seq`` with ``vertices (K, V, 3)`` at :func:`resample_times` and ``fps = rate``;
        ``metadata["resampled_from"]`` holds the source's ``fps`` and ``frames``.
    """
    t = resample_times(seq.n_frames, seq.fps, rate)
    v = np.asarray(seq.vertices)
    lo = np.minimum(np.floor(t).astype(np.int64), seq.n_frames - 1)
    hi = np.minimum(lo + 1, seq.n_frames - 1)
    w = (t - lo).astype(np.float32)[:, None, None]
    vertices = v[lo] * (1 - w) + v[hi] * w
    meta = {**seq.metadata, "resampled_from": {"fps": seq.fps, "frames": seq.n_frames}}
    return dataclasses.replace(seq, vertices=vertices, fps=float(rate), metadata=meta)
