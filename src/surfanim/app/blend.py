"""``surfanim blend``: a time-warped blend of stored sequences, stored and written out."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from surfanim.errors import InputError, ParameterError, TopologyMismatchError
from surfanim.files import check_name, check_output
from surfanim.outputs import result_folder

__all__ = ["BlendRequest", "BlendResult", "run_blend"]


@dataclass(frozen=True)
class BlendRequest:
    """Which stored sequences to blend, with which weights, and where; checked when made.

    Attributes
    ----------
    sequences : tuple of str
        At least two sequences of one connectivity (4D video of one character).
    weights : tuple of float
        One non-negative weight per sequence, not all zero; normalised to sum to 1 (with a
        note when they did not).
    out : Path
        The result folder (``store/``, ``NAME.glb``, ``NAME.usdc``, ``animation.mp4``,
        ``report.json``: see :mod:`surfanim.outputs`); must be new or empty unless ``replace``.
    method : {"nonlinear", "linear"}
        Rotation-aware Poisson blend (default) or vertex interpolation.
    name : str, optional
        The blend's sequence name (default ``blend_<name><weight>_...``); a plain file name.
    video : bool
        Render ``animation.mp4`` too.
    width, height : int
        Video size, pixels (even).
    replace : bool
        Overwrite a non-empty ``out``, and in the ``into`` database a stored sequence called
        ``name``.

    Raises
    ------
    ParameterError
        Fewer than two sequences, a weight per sequence missing, weights negative or all zero,
        an unknown method.
    InputError
        ``name`` is not a plain file name.

    Examples
    --------
    >>> from surfanim.app import BlendRequest
    >>> r = BlendRequest(("walk", "jog"), (1, 3), "out/b")
    >>> r.shares, r.sequence_name
    ((0.25, 0.75), 'blend_walk0.25_jog0.75')
    """

    sequences: tuple[str, ...]
    weights: tuple[float, ...]
    out: Path
    method: Literal["nonlinear", "linear"] = "nonlinear"
    name: str | None = None
    video: bool = True
    width: int = 640
    height: int = 480
    replace: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "sequences", tuple(self.sequences))
        object.__setattr__(self, "weights", tuple(float(w) for w in self.weights))
        object.__setattr__(self, "out", Path(self.out))
        names, weights = self.sequences, self.weights
        if len(names) < 2 or len(names) != len(weights):
            raise ParameterError(
                f"sequences and weights need the same number (at least 2) of entries, got {len(names)} and "
                f"{len(weights)}",
                "sequences",
                "weights",
            )
        if not all(np.isfinite(w) and w >= 0 for w in weights) or sum(weights) <= 0:
            raise ParameterError(
                f"weights must be finite, non-negative and not all zero, got {list(weights)}", "weights"
            )
        if self.method not in ("nonlinear", "linear"):
            raise ParameterError(f"method must be nonlinear or linear, got {self.method!r}", "method")
        if self.name is not None:
            check_name(self.name)

    @property
    def shares(self) -> tuple[float, ...]:
        """The weights normalised to sum to 1."""
        total = sum(self.weights)
        return tuple(w / total for w in self.weights)

    @property
    def sequence_name(self) -> str:
        """``name``, or the default ``blend_<name><share>_...``."""
        default = "blend_" + "_".join(f"{n}{w:.2f}" for n, w in zip(self.sequences, self.shares, strict=False))
        return default if self.name is None else self.name


@dataclass(frozen=True)
class BlendResult:
    """What a blend made.

    Attributes
    ----------
    request : BlendRequest
        What was asked.
    name : str
        The blend's sequence name.
    frames : int
        Its frames (the time-warped common length).
    speed : float
        Its root's mean ground speed, m/s.
    timings : dict
        Seconds per stage (``blend``, ``render``).
    files : tuple of str or None
        The result folder's files (set when the report is written).
    into : str or None
        The database the blend was added to.
    """

    request: BlendRequest
    name: str
    frames: int
    speed: float
    timings: dict
    files: tuple[str, ...] | None = None
    into: str | None = None

    def to_json(self) -> dict:
        """The report: sources, normalised weights and the weights as given, method, name,
        frames, speed in m/s, timings in seconds, the folder's files (and ``into``)."""
        rq = self.request
        report = {
            "sequences": list(rq.sequences),
            "weights": list(rq.shares),
            "weights_given": list(rq.weights),
            "method": rq.method,
            "name": self.name,
            "frames": self.frames,
            "speed": self.speed,
            "timings": self.timings,
        }
        if self.files is not None:
            report["outputs"] = list(self.files)
        if self.into is not None:
            report["into"] = self.into
        return report


def run_blend(store, request: BlendRequest, *, into=None, bar=None, log=print) -> BlendResult:
    """Time-warp the request's stored sequences onto one another and blend them.

    The blend is written to the result folder ``request.out`` and, only when ``into`` names
    one, added to a database (the source database is never changed otherwise, so what a later
    ``synthesize`` finds stays what was ingested).

    Parameters
    ----------
    store : Store
        The database holding the sources (read only).
    request : BlendRequest
        What to blend and where.
    into : Store, optional
        A database to add the blend to (it may be ``store``).
    bar : callable, optional
        Progress-bar factory, ``bar(total, desc)``; default :func:`surfanim.progress.bar`.
    log : callable
        ``log(message)`` for notes.

    Returns
    -------
    BlendResult
        What was made; its ``to_json()`` is ``report.json`` (with ``into``).

    Raises
    ------
    UnknownSequenceError
        A name not in the store.
    TopologyMismatchError
        The sequences do not share one connectivity.
    FrameRateMismatchError
        The sequences have different frame rates.
    InputError
        ``out`` not empty (without ``replace``); the name already a sequence of ``into``
        (without ``replace``); an odd video size.
    MemoryLimitError
        The blend would not fit in memory.
    RenderError
        No OpenGL context or video writer for the video.
    """
    from surfanim.blend.timewarp import blend_sequences

    if bar is None:
        from surfanim.progress import bar
    rq = request
    check_output(rq.out, rq.replace)
    seqs = _sources(store, rq)
    if abs(sum(rq.weights) - 1.0) > 1e-9:  # said, not silently changed: the blend uses the shares
        log(
            f"note: weights {', '.join(f'{w:g}' for w in rq.weights)} sum to {sum(rq.weights):g}; normalised to "
            f"{', '.join(f'{w:.3g}' for w in rq.shares)}"
        )
    name = rq.sequence_name
    check_name(name)
    if into is not None and name in into.sequence_names and not rq.replace:
        raise InputError(f"--name: {name!r} is already a sequence of {into.path} (use --replace to overwrite it)")
    t = time.perf_counter()
    with bar(None, "blend") as step:
        verts = blend_sequences(
            [s.vertices for s in seqs], seqs[0].faces, list(rq.weights), method=rq.method, progress=step
        )
    timings = {"blend": time.perf_counter() - t}
    seq = _blended_sequence(name, verts, seqs[0], rq)
    result = BlendResult(rq, name, seq.n_frames, seq.distance_travelled() / seq.duration, timings)
    with result_folder(rq.out, log=log) as folder:
        folder.add_sequence(seq)
        if rq.video:
            timings["render"] = folder.add_video(seq, width=rq.width, height=rq.height, bar=bar)
        result = folder.add_result(result)
    if into is not None:
        into.write_sequences([seq], replace=rq.replace)
        result = replace(result, into=str(into.path))
    return result


def _sources(store, rq: BlendRequest) -> list:
    """The stored sources, refused unless they share a frame rate and one connectivity and
    the blend fits in memory."""
    from surfanim.data.timing import common_rate
    from surfanim.io.export import check_output_memory

    store.require(list(rq.sequences), option="--sequences")
    seqs = [store.load_sequence(n) for n in rq.sequences]
    common_rate({s.name: s.fps for s in seqs}, "--sequences")
    if not all(s.consistent_topology for s in seqs) or not all(np.array_equal(s.faces, seqs[0].faces) for s in seqs):
        raise TopologyMismatchError("blending needs sequences of one mesh connectivity (4D video of one character)")
    # Time-warped to a common length: at most the longest input's frames, each input aligned.
    longest = max(s.n_frames for s in seqs)
    check_output_memory(longest * (1 + len(seqs)), seqs[0].n_vertices, "blend shorter sequences")
    return seqs


def _blended_sequence(name: str, verts, first, rq: BlendRequest):
    """The blend as a sequence with the first source's connectivity, texture and colours."""
    from surfanim.data.sequence import MeshSequence

    return MeshSequence(
        name,
        verts,
        first.faces,
        fps=first.fps,
        uv=first.uv,
        uv_faces=first.uv_faces,
        texture=first.texture,
        colors=first.colors,
        metadata={"blend": {"sequences": list(rq.sequences), "weights": list(rq.shares), "method": rq.method}},
    )
