"""Compile every numba kernel of the pipeline into its cache, once after installing.

numba compiles a kernel on its first call and keeps it in ``__pycache__`` beside the source
(or numba's user cache where that is read-only), keyed by the source and the CPU. A fresh
install would otherwise spend the compilation in the user's first runs: ~20 s in the first
path search, ~13 s more in the demo's histograms, similarity, transitions and blends.
:func:`compile_all` runs each stage once on a tiny studio so every kernel is compiled with the
argument types the pipeline passes.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np


def compile_kernels() -> float:
    """Compile the label search's numba kernels into their cache now; returns the seconds taken.

    numba compiles a kernel on its first call and keeps it in ``__pycache__`` beside the
    source (or numba's user cache where that is read-only), keyed by the source and the CPU;
    compiling them all takes ~20 s on a quiet 2-core machine, which the first path search of a
    fresh install would otherwise spend (``surfanim warm`` and ``make`` call this once after
    installing). Solves a two-sequence graph under each combination of targets, so every
    kernel and branch the searches use is compiled with the argument types they pass.
    """
    from surfanim.graph.path import optimal_path
    from surfanim.graph.records import Transition

    t0 = time.perf_counter()
    frames = {"a": 40, "b": 40}
    steps = {"a": np.full(40, 0.03), "b": np.full(40, 0.05)}
    trans = [
        Transition(src, m, dst, n, L=2, cost=0.01, angle=0.0)
        for src, m, dst, n in (("a", 30, "b", 5), ("b", 30, "a", 5), ("a", 35, "a", 4), ("b", 35, "b", 4))
    ]
    for kw in ({}, {"time": 120}, {"distance": 4.0}, {"distance": 4.0, "time": 120}):
        optimal_path(frames, steps, trans, ("a", 0), ("b", 39), **kw)
    return time.perf_counter() - t0


def compile_all(log=None) -> dict[str, float]:
    """Compile the kernels of the path search, the shape stages and the blends.

    Parameters
    ----------
    log : callable, optional
        ``log(message)`` after each group.

    Returns
    -------
    dict
        Seconds per group: ``path search``, ``shape and graph``, ``blending`` and
        ``4D Video Textures``.
    """
    seconds = {"path search": compile_kernels()}
    if log:
        log(f"path search kernels compiled ({seconds['path search']:.1f} s)")
    t = time.perf_counter()
    from surfanim.data.store import Store
    from surfanim.graph.build import build_graph
    from surfanim.studio import build_studio

    db = build_studio(n_vertices=2000, motions=["stand", "walk"])
    with tempfile.TemporaryDirectory(prefix="surfanim-warm-") as tmp:
        store = Store.create(Path(tmp) / "db")
        store.write_sequences(list(db))
        build_graph(store)  # histograms (weld, holes, winding, bins), similarity, transitions
    seconds["shape and graph"] = time.perf_counter() - t
    if log:
        log(f"histogram, similarity and transition kernels compiled ({seconds['shape and graph']:.1f} s)")
    t = time.perf_counter()
    from surfanim.blend.timewarp import blend_sequences

    walk, stand = db["walk"], db["stand"]
    n = min(walk.n_frames, stand.n_frames, 12)
    blend_sequences([walk.vertices[:n], stand.vertices[:n]], walk.faces, [0.5, 0.5])
    seconds["blending"] = time.perf_counter() - t
    t = time.perf_counter()
    from surfanim.appearance.fvv import _weighted_mean

    _weighted_mean(np.zeros((2, 4, 4, 3), np.uint8), np.ones((2, 4, 4), bool), np.full(2, 0.5, np.float32))
    seconds["4D Video Textures"] = time.perf_counter() - t
    if log:
        log(f"blending kernels compiled ({seconds['blending'] + seconds['4D Video Textures']:.1f} s)")
    return seconds
