"""The front door: the Surface Motion Graph pipeline on an in-memory database.

These functions run the same kernels as the command line, without a store (nothing is
cached): for notebooks, scripts and tests. For large databases, or to reuse results between
runs, use a store (:func:`surfanim.graph.build.build_graph`), which caches every stage.
"""

from __future__ import annotations

import numpy as np

from surfanim.data.database import Database
from surfanim.graph.transitions import TransitionParams
from surfanim.shape.histogram import HistogramParams

__all__ = ["similarity", "transitions"]


def _similarity(db: Database, histogram: HistogramParams, block: int):
    from surfanim.shape.histogram import database_histograms
    from surfanim.shape.similarity import similarity_matrix

    hist, _, _ = database_histograms(db, histogram)
    dist, shift = similarity_matrix(hist, histogram.sub, block=block)
    return dist, shift, hist.shape[3]


def similarity(
    db: Database, *, histogram: HistogramParams = HistogramParams(), block: int = 1024
) -> tuple[np.ndarray, np.ndarray]:
    """Rotation-invariant shape dissimilarity of every pair of frames (chapter Eq. 16.12).

    Parameters
    ----------
    db : Database
        Frames are numbered across the database: sequence ``k``'s frame ``i`` is
        ``db.frame_offsets[k] + i``.
    histogram : HistogramParams
        Shape histogram bins and the rotation search step.
    block : int
        Frames per block of the matrix product (memory ~ 40 x block^2 x 4 bytes).

    Returns
    -------
    dist : (N, N) float32
        Symmetric, zero on the diagonal.
    angle : (N, N) float32
        Radians: the rotation about y that best aligns frame ``j`` with frame ``i``.

    Raises
    ------
    InputError
        The database is empty.
    """
    from surfanim.errors import InputError
    from surfanim.shape.similarity import shift_to_angle

    if not len(db):
        raise InputError("the database has no sequences")
    dist, shift, fine = _similarity(db, histogram, block)
    return dist, shift_to_angle(shift, fine).astype(np.float32)


def transitions(
    db: Database,
    *,
    histogram: HistogramParams = HistogramParams(),
    params: TransitionParams = TransitionParams(),
    block: int = 1024,
) -> list:
    """Transitions between and within the sequences of ``db`` (chapter Eq. 16.8-16.10).

    Parameters
    ----------
    db : Database
    histogram : HistogramParams
    params : TransitionParams
        Blend window lengths, transitions kept per pair, shortest loop.
    block : int
        As :func:`similarity`.

    Returns
    -------
    list of Transition
        Every transition found, each ``(source, m) -> (target, n)`` with its blend half-length
        ``L``, distortion ``cost`` and alignment ``angle`` (radians).

    Raises
    ------
    InputError
        The database is empty.
    """
    from surfanim.errors import InputError
    from surfanim.graph.transitions import find_transitions

    if not len(db):
        raise InputError("the database has no sequences")
    dist, shift, fine = _similarity(db, histogram, block)
    return find_transitions(dist, shift, db.frame_offsets, db.names, params, fine)
