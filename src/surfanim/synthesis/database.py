"""What a synthesis measures of a stored database before it plans: the root steps of every
sequence (cached as the store's ``centroids`` stage), the memory and disk a synthesis of so many
frames needs, and the key-frames. The run itself is :mod:`surfanim.app.synthesize`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from surfanim.synthesis.plan import ground_steps

CENTROIDS_ALGORITHM = 1


def database_steps(store, bar=None) -> dict[str, np.ndarray]:
    """Per sequence, the ground distance frame to frame of its root trajectory (the surface
    centroid averaged over about one cycle: an in-place clip steps ~0 m).

    The centroids are cached in the store as its ``centroids`` stage (keyed by its content
    hash); the root steps are derived from them on each call (a moving window: cheap), so
    a change to how the root is measured needs no new cache version.

    Parameters
    ----------
    store : Store
        The database.
    bar : callable, optional
        Unused.

    Returns
    -------
    dict of str to (F,) float64
        Metres from frame f to f + 1 (:func:`~surfanim.synthesis.plan.ground_steps`).

    Raises
    ------
    StoreError
        The store is locked by another writer, or a sequence cannot be read.
    """

    def compute(g):
        for name in store.sequence_names:
            g.create_array(name, data=store.load_sequence(name).centroids())

    found = store.stage("centroids", {}, [store.content_hash], CENTROIDS_ALGORITHM, compute).group
    fps = {e.name: e.fps for e in store.entries}
    return {name: ground_steps(np.asarray(found[name][...]), fps[name]) for name in store.sequence_names}


def check_synthesis_budget(store, frames: int, out: Path, lower: str) -> None:
    """Refuse a synthesis of ``frames`` frames that would not fit.

    A database of one connectivity streams its frames to disk (memory stays flat; the disk
    takes the frames twice while they are written, the GLB's morph targets and its weights,
    frames x (frames - 1) floats); 3D video is made in memory
    (:func:`surfanim.io.export.check_output_memory`). The largest per-frame mesh sizes both.

    Parameters
    ----------
    store : Store
        The database.
    frames : int
        Output frames.
    out : Path
        The result folder (its disk is measured).
    lower : str
        The options that lower the figures, for the message.

    Raises
    ------
    MemoryLimitError
        When the memory or the disk would not hold it.
    """
    from surfanim.io.export import check_output_memory, glb_weight_bytes
    from surfanim.io.glb import check_glb_size
    from surfanim.memory import check_disk

    entries = store.entries
    vertices = max((e.vertices for e in entries), default=0)
    consistent = all(e.consistent_topology for e in entries) and len({e.topology for e in entries}) <= 1
    if consistent:
        check_disk(
            3.2 * 12.0 * vertices * frames + glb_weight_bytes(frames),
            out.parent,
            f"synthesizing {frames} frames of {vertices} vertices",
            lower,
        )
    else:
        check_output_memory(frames, vertices, lower, faces=max((e.faces for e in entries), default=0), consistent=False)
    # The result folder's GLB: refused now, not after the search and the frames (94 s at 30,000).
    check_glb_size(
        frames, vertices, f"synthesizing {frames} frames of {vertices} vertices", lower, consistent=consistent
    )


def check_keys(store, keys: list[tuple[str, int]]) -> None:
    """Refuse a key-frame whose sequence is not stored or whose frame lies outside it, before
    any graph is built (the command line calls it before building the graph too).

    Parameters
    ----------
    store : Store
    keys : list of (str, int)
        ``(sequence, frame)`` key-frames.

    Raises
    ------
    UnknownSequenceError, NoPathError
        Naming the ``--key``.
    """
    from surfanim.graph.problem import check_key

    store.require([seq for seq, _ in keys], option="--key")
    frames = {e.name: e.frames for e in store.entries}
    for key in keys:
        check_key(frames, key)
