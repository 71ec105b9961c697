"""The front door: the Surface Motion Graph pipeline on an in-memory database.

These functions run the same kernels as the command line, without a store (nothing is
cached): for notebooks, scripts and tests. For large databases, or to reuse results between
runs, use a store (:func:`surfanim.graph.build.build_graph`), which caches every stage.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from surfanim.data.database import Database
from surfanim.data.sequence import MeshSequence
from surfanim.graph.transitions import TransitionParams
from surfanim.shape.histogram import HistogramParams
from surfanim.solvers import Solver

__all__ = ["Synthesis", "similarity", "synthesize", "transitions"]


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
    ParameterError
        The resolved voxel size or radius is not positive.

    Examples
    --------
    >>> import surfanim
    >>> db = surfanim.build_studio(n_vertices=2000, motions=["stand", "walk"])  # a tiny studio
    >>> dist, angle = surfanim.similarity(db)
    >>> dist.shape == (db.n_frames, db.n_frames) and bool((dist.diagonal() == 0).all())
    True
    >>> bool((dist == dist.T).all())  # symmetric
    True
    """
    from surfanim.shape.similarity import database_similarity, pair_angle

    dist, shift, fine, headings = database_similarity(db, histogram, block)
    return dist, pair_angle(shift, fine, headings[:, None], headings[None, :]).astype(np.float32)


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
        The sequences, in memory.
    params : TransitionParams
        Blend window lengths, transitions kept per pair, shortest loop.
    histogram, block : HistogramParams, int
        As :func:`similarity`.

    Returns
    -------
    list of Transition
        Every transition found, each ``(source, m) -> (target, n)`` with its blend half-length
        ``L``, distortion ``cost`` and alignment ``angle`` (radians).

    Raises
    ------
    InputError, ParameterError
        As :func:`similarity`: the database is empty; the resolved voxel size or radius is
        not positive.

    Examples
    --------
    >>> import surfanim
    >>> db = surfanim.build_studio(n_vertices=2000, motions=["stand", "walk"])
    >>> found = surfanim.transitions(db)
    >>> len(found) > 0 and all(t.cost >= 0 and t.L >= 1 for t in found)
    True
    """
    from surfanim.graph.transitions import database_transitions

    return database_transitions(db, histogram, params, block)


@dataclass(frozen=True)
class Synthesis:
    """What :func:`synthesize` returns.

    Attributes
    ----------
    sequence : MeshSequence
        The new motion, ``plan.frames`` frames.
    plan : Plan
        The path: segments, transitions, frames, metres and cost, per interval and in all.
    blends : list of TransitionBlend
        Per transition of the plan, how it was played (blend half-length, output frame,
        method).
    """

    sequence: MeshSequence  # the new motion
    plan: Any  # surfanim.synthesis.plan.Plan: segments, transitions, frames, metres, cost
    blends: list  # surfanim.synthesis.concat.TransitionBlend per transition: how it was played


def synthesize(
    db: Database,
    keys: list[tuple[str, int]],
    *,
    distance: float | None = None,
    frames: int | None = None,
    graph=None,
    w_dist: float = 1 / 0.3,
    w_time: float = 1 / 10,
    solver: Solver = "label",
    name: str = "synthesis",
) -> Synthesis:
    """New motion through key-frames on the Surface Motion Graph (chapter Eq. 16.1-16.7).

    The optimal path between consecutive key-frames (hard constraints) under a distance and
    frame-count target (soft, for every interval alike), concatenated with aligned non-linear
    blends. ``surfanim synthesize`` does the same from a store and writes a result folder.

    Parameters
    ----------
    db : Database
        The sequences, in memory.
    keys : list of (str, int)
        Key-frames ``(sequence, frame)``, at least two, in order.
    distance : float, optional
        Target ground distance of each interval, metres.
    frames : int, optional
        Target frame count of each interval, both key-frames included.
    graph : SurfaceMotionGraph, optional
        Default: ``SurfaceMotionGraph.from_database(db)``.
    w_dist, w_time : float
        Cost per metre of distance error and per frame of time error (the chapter's).
    solver : {"label", "milp"}
        A key of ``surfanim.solvers.SOLVERS``.
    name : str
        The new sequence's name.

    Returns
    -------
    Synthesis
        The new sequence, its plan and how each transition was blended.

    Raises
    ------
    InputError
        Fewer than two key-frames, an empty database, a graph without transitions for
        key-frames in different sequences, a negative ``distance``, ``frames`` below 1, a
        weight out of range, or an unknown ``solver``.
    NoPathError
        A key-frame names an unknown sequence or a frame outside it, or no path joins two
        consecutive key-frames.

    Examples
    --------
    >>> import surfanim
    >>> db = surfanim.build_studio(n_vertices=2000, motions=["stand", "walk"])
    >>> result = surfanim.synthesize(db, [("stand", 0), ("walk", 60)], frames=150)
    >>> result.sequence.n_frames, result.plan.frames
    (150, 150)
    >>> result.sequence.n_vertices == db["walk"].n_vertices
    True
    """
    from surfanim.data.timing import common_rate
    from surfanim.graph.motion_graph import SurfaceMotionGraph
    from surfanim.synthesis.concat import concatenate
    from surfanim.synthesis.plan import Interval, ground_steps, plan_path

    common_rate({s.name: s.fps for s in db})
    if graph is None:
        graph = SurfaceMotionGraph.from_database(db)
    steps = {s.name: ground_steps(s.centroids(), s.fps) for s in db}
    intervals = [Interval(distance=distance, frames=frames) for _ in keys[1:]]  # plan_path checks len(keys) >= 2
    plan = plan_path(graph, steps, keys, intervals, w_dist=w_dist, w_time=w_time, solver=solver)
    used = {seg.sequence for seg in plan.segments}
    sequence, blends = concatenate(plan, {n: db[n] for n in used}, name=name)
    return Synthesis(sequence, plan, blends)
