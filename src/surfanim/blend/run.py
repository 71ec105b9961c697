"""``surfanim blend``: a time-warped blend of stored sequences, stored and written out."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Literal

import numpy as np

from surfanim.errors import InputError, ParameterError, TopologyMismatchError
from surfanim.files import check_name, check_output
from surfanim.outputs import result_folder

__all__ = ["blend_run"]


def blend_run(
    store,
    names: list[str],
    weights: list[float],
    out: str | Path,
    *,
    method: Literal["nonlinear", "linear"] = "nonlinear",
    name: str | None = None,
    video: bool = True,
    width: int = 640,
    height: int = 480,
    replace: bool = False,
    into=None,
    bar=None,
    log=print,
) -> dict:
    """Time-warp stored sequences ``names`` onto one another and blend them with ``weights``.

    The blend is written to the result folder ``out`` (``store/``, ``NAME.glb``,
    ``NAME.usdc``, ``animation.mp4``, ``report.json``: see :mod:`surfanim.outputs`) and, only
    when ``into`` names one, added to a database (the source database is never changed
    otherwise, so what a later ``synthesize`` finds stays what was ingested).

    Parameters
    ----------
    store : Store
        The database holding the sources (read only).
    names : list of str
        At least two sequences of one connectivity (4D video of one character).
    weights : list of float
        One non-negative weight per sequence, not all zero; normalised to sum to 1 (with a
        note through ``log`` when they did not).
    out : str or Path
        The result folder; must be new or empty unless ``replace``.
    method : {"nonlinear", "linear"}
        Rotation-aware Poisson blend (default) or vertex interpolation.
    name : str, optional
        The blend's sequence name (default ``blend_<name><weight>_...``); a plain file name.
    video : bool
        Render ``animation.mp4`` too.
    width, height : int
        Video size, pixels (even).
    replace : bool
        Overwrite a non-empty ``out``, and in ``into`` a stored sequence called ``name``.
    into : Store, optional
        A database to add the blend to (it may be ``store``).
    bar : callable, optional
        Progress-bar factory, ``bar(total, desc)``; default :func:`surfanim.progress.bar`.
    log : callable
        ``log(message)`` for notes.

    Returns
    -------
    dict
        The report (sources, normalised weights and the weights as given, method, name,
        frames, speed in m/s, timings in seconds).

    Raises
    ------
    ParameterError
        Fewer than two sequences, a weight per sequence missing, weights negative or all zero.
    UnknownSequenceError
        A name not in the store.
    TopologyMismatchError
        The sequences do not share one connectivity.
    FrameRateMismatchError
        The sequences have different frame rates.
    InputError
        ``out`` not empty (without ``replace``); ``name`` already a stored sequence (without
        ``replace``) or not a plain file name; an odd video size.
    RenderError
        No OpenGL context or video writer for the video.
    """
    from surfanim.blend.timewarp import blend_sequences
    from surfanim.data.sequence import MeshSequence

    if bar is None:
        from surfanim.progress import bar
    if len(names) < 2 or len(names) != len(weights):
        raise ParameterError(
            f"sequences and weights need the same number (at least 2) of entries, got {len(names)} and {len(weights)}",
            "sequences",
            "weights",
        )
    if not all(np.isfinite(w) and w >= 0 for w in weights) or sum(weights) <= 0:
        raise ParameterError(f"weights must be finite, non-negative and not all zero, got {list(weights)}", "weights")
    out = Path(out)
    check_output(out, replace)
    store.require(names, option="--sequences")
    seqs = [store.load_sequence(n) for n in names]
    from surfanim.data.timing import common_rate

    common_rate({s.name: s.fps for s in seqs}, "--sequences")
    if not all(s.consistent_topology for s in seqs) or not all(np.array_equal(s.faces, seqs[0].faces) for s in seqs):
        raise TopologyMismatchError("blending needs sequences of one mesh connectivity (4D video of one character)")
    from surfanim.io.export import check_output_memory

    # Time-warped to a common length: at most the longest input's frames, each input aligned.
    longest = max(s.n_frames for s in seqs)
    check_output_memory(longest * (1 + len(seqs)), seqs[0].n_vertices, "blend shorter sequences")
    total = sum(weights)
    share = [w / total for w in weights]
    if abs(total - 1.0) > 1e-9:  # said, not silently changed: the blend uses the shares
        log(
            f"note: weights {', '.join(f'{w:g}' for w in weights)} sum to {total:g}; normalised to "
            f"{', '.join(f'{w:.3g}' for w in share)}"
        )
    default = "blend_" + "_".join(f"{n}{w:.2f}" for n, w in zip(names, share, strict=False))
    name = check_name(default if name is None else name)
    if into is not None and name in into.sequence_names and not replace:
        raise InputError(f"--name: {name!r} is already a sequence of {into.path} (use --replace to overwrite it)")
    t = time.perf_counter()
    with bar(None, "blend") as step:
        verts = blend_sequences([s.vertices for s in seqs], seqs[0].faces, weights, method=method, progress=step)
    timings = {"blend": time.perf_counter() - t}
    first = seqs[0]
    seq = MeshSequence(
        name,
        verts,
        first.faces,
        fps=first.fps,
        uv=first.uv,
        uv_faces=first.uv_faces,
        texture=first.texture,
        colors=first.colors,
        metadata={"blend": {"sequences": names, "weights": share, "method": method}},
    )
    report = {
        "sequences": names,
        "weights": share,
        "weights_given": list(weights),
        "method": method,
        "name": name,
        "frames": seq.n_frames,
        "speed": seq.distance_travelled() / seq.duration,
        "timings": timings,
    }
    with result_folder(out, log=log) as folder:
        folder.add_sequence(seq)
        if video:
            timings["render"] = folder.add_video(seq, width=width, height=height, bar=bar)
        folder.add_report(report)
    if into is not None:
        into.write_sequences([seq], replace=replace)
        report["into"] = str(into.path)
    return report
