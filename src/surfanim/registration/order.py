"""The order in which to register frames: along a minimum spanning tree of shape distances.

Tracking frame after frame in time accumulates error over the whole sequence and is lost at
a cut; registering each frame from its most similar frame already registered keeps the chains
short and joins sequences (Huang et al. 2011, "Global temporal registration of multiple
non-rigid surface sequences"). Prim's algorithm grows the tree from the template frame; the
frames are visited depth first, so each frame's parent is registered before it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["registration_order"]


def registration_order(dist: np.ndarray, root: int = 0) -> list[tuple[int, int]]:
    """Frames in registration order, each with the frame it starts from.

    Parameters
    ----------
    dist : (F, F) float
        Symmetric shape distances between all frames of all sequences
        (:func:`surfanim.shape.similarity.database_similarity`); ``inf`` where not comparable.
    root : int
        The template's frame.

    Returns
    -------
    list of (frame, parent)
        Every frame reachable from ``root`` once, depth first along Prim's minimum spanning
        tree; the root's parent is ``-1``. Ties go to the lowest frame index.

    Raises
    ------
    ValueError
        If ``dist`` is not square.
    """
    d = np.asarray(dist, np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise ValueError(f"dist must be a square (F, F) matrix, got shape {d.shape}")
    parent = _prim(d, root)
    children: list[list[int]] = [[] for _ in range(len(d))]
    for frame in np.argsort(d[parent.clip(0), np.arange(len(d))], kind="stable"):
        if parent[frame] >= 0:
            children[parent[frame]].append(int(frame))
    order, stack = [], [(root, -1)]
    while stack:
        frame, up = stack.pop()
        order.append((frame, up))
        stack.extend((c, frame) for c in reversed(children[frame]))
    return order


def _prim(d: np.ndarray, root: int) -> np.ndarray:
    """Each frame's parent in Prim's tree from ``root`` (``-1``: the root, or unreachable)."""
    n = len(d)
    parent = np.full(n, -1)
    best = np.full(n, np.inf)
    done = np.zeros(n, bool)
    best[root] = 0.0
    for _ in range(n):
        cand = np.where(done, np.inf, best)
        frame = int(np.argmin(cand))
        if not np.isfinite(cand[frame]):
            break
        done[frame] = True
        closer = ~done & (d[frame] < best)
        best[closer] = d[frame, closer]
        parent[closer] = frame
    return parent
