"""Building a Surface Motion Graph from a store, reusing every cached stage.

histograms -> similarity matrix -> transitions -> graph. Each stage's result is a derived
group of the store keyed by its parameters and the key of its input (the database's content
hash for the histograms), so an unchanged rerun reads everything from the store and any
change recomputes exactly what depends on it.
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np

from surfanim.data.store import StageResult
from surfanim.errors import InputError, ParameterError
from surfanim.graph.motion_graph import SurfaceMotionGraph
from surfanim.graph.transitions import TransitionParams, find_transitions
from surfanim.shape.histogram import HistogramParams, database_histograms

#: Bumped whenever a stage's algorithm changes, so results of older code are never reused.
ALGORITHM = {"histograms": 2, "similarity": 1, "graph": 2}


class _Sequences:
    """Re-iterable view of a store's sequences, loaded one at a time (bounded memory)."""

    def __init__(self, store):
        self.store = store

    def __iter__(self):
        for name in self.store.sequence_names:
            yield self.store.load_sequence(name)

    @property
    def n_frames(self) -> int:
        return sum(s["frames"] for s in self.store.describe()["sequences"])


def histograms_stage(store, params: HistogramParams, bar) -> StageResult:
    """Shape histograms of every frame: ``hist (N, shells, theta, phi * sub) float32``,
    ``volumes (N,)`` and the resolved parameters (voxel, radius) in the attrs."""

    def compute(g):
        seqs = _Sequences(store)
        with bar(seqs.n_frames, "histograms") as step:
            hist, resolved, volumes = database_histograms(seqs, params, progress=step)
        g.create_array("hist", data=hist, chunks=(min(len(hist), 4096),) + hist.shape[1:])
        g.create_array("volumes", data=volumes)
        g.attrs["resolved"] = resolved.to_dict()

    return store.stage("histograms", params.to_dict(), [store.content_hash], ALGORITHM["histograms"], compute)


def _usable_scheduler(scheduler: str | None) -> str | None:
    """``scheduler``, or ``"local"`` when dask is missing and its threads were only the default."""
    if scheduler in (None, "local"):
        return scheduler
    try:
        import dask  # noqa: F401
    except ImportError:
        if scheduler != "threads":
            raise InputError("--scheduler needs the 'dask' extra: pip install 'surfanim[dask]'") from None
        return "local"
    return scheduler


def similarity_stage(
    store, histograms: StageResult, *, sub: int, scheduler: str | None, block: int, bar
) -> StageResult:
    """The rotation-invariant similarity matrix: ``dist (N, N) float32`` and the best shift
    ``shift (N, N) int16``, in ``block``-square chunks, on dask unless ``scheduler="local"``."""
    from surfanim.shape.similarity import rotation_invariant_mean, similarity_matrix

    scheduler = _usable_scheduler(scheduler)
    hist_group = histograms.group

    def compute(g):
        hist = hist_group["hist"]
        n = hist.shape[0]
        chunks = (min(block, n), min(block, n))
        dist = g.create_array("dist", shape=(n, n), dtype="float32", chunks=chunks)
        shift = g.create_array("shift", shape=(n, n), dtype="int16", chunks=chunks)
        g.attrs["fine_bins"] = int(hist.shape[3])
        n_blocks = -(-n // block)
        with bar(n_blocks * (n_blocks + 1) // 2, "similarity", unit="block") as step:
            if scheduler in (None, "local"):
                similarity_matrix(hist[...], sub, block=block, out_dist=dist, out_shift=shift, progress=step)
            else:
                from surfanim.shape.distributed import similarity_dask

                mean = rotation_invariant_mean(hist[...])  # the tasks centre their blocks on it
                similarity_dask(
                    str(hist_group.store.root),
                    str(g.store.root),
                    mean,
                    sub,
                    n,
                    block,
                    scheduler=scheduler,
                    progress=step,
                )

    return store.stage("similarity", {"sub": sub, "block": block}, [histograms.key], ALGORITHM["similarity"], compute)


def transitions_stage(store, similarity: StageResult, params: TransitionParams, bar) -> StageResult:
    """Transitions found on the similarity matrix; the graph is stored as JSON in the attrs."""
    entries = store.describe()["sequences"]

    def compute(g):
        names = [e["name"] for e in entries]
        offsets = np.concatenate([[0], np.cumsum([e["frames"] for e in entries])])
        sim = similarity.group
        fine = int(sim.attrs["fine_bins"])
        with bar(len(names) ** 2, "transitions", unit="pair") as step:
            trans = find_transitions(sim["dist"], sim["shift"], offsets, names, params, fine, progress=step)
        graph = SurfaceMotionGraph(
            [{"name": e["name"], "frames": e["frames"]} for e in entries], trans, {"transitions": params.to_dict()}
        )
        g.attrs["graph"] = graph.to_dict()

    return store.stage("graph", params.to_dict(), [similarity.key], ALGORITHM["graph"], compute)


def build_graph(
    store,
    *,
    histogram: HistogramParams = HistogramParams(),
    transitions: TransitionParams = TransitionParams(),
    scheduler: str | None = "threads",
    block: int = 1024,
    bar=None,
) -> tuple[SurfaceMotionGraph, Any, list[StageResult]]:  # Any: the zarr similarity group
    """Histograms, similarity matrix and transitions of ``store``, each reused when cached.

    Parameters
    ----------
    store : Store
    histogram, transitions : HistogramParams, TransitionParams
    scheduler : str or None
        ``"threads"`` (dask's local threaded scheduler), ``"local"`` (plain in-process
        loop), or a dask.distributed scheduler address such as ``"tcp://10.0.0.5:8786"``.
    block : int
        Similarity block size in frames (= the store's chunk).

    Returns
    -------
    graph : SurfaceMotionGraph
    similarity : zarr.Group
        ``dist (N, N) float32`` and ``shift (N, N) int16``.
    stages : list of StageResult
        Histograms, similarity and transitions, each saying whether it was reused.

    Raises
    ------
    InputError
        The store has no sequences, or dask is asked for and not installed.
    ParameterError
        ``block`` is not positive.
    """
    if bar is None:
        from surfanim.progress import bar
    if not store.sequence_names:
        raise InputError(f"{store.path}: the database has no sequences")
    if block <= 0:
        raise ParameterError(f"block must be positive, got {block}", "block")
    hist = histograms_stage(store, histogram, bar)
    sim = similarity_stage(store, hist, sub=histogram.sub, scheduler=scheduler, block=block, bar=bar)
    trans = transitions_stage(store, sim, transitions, bar)
    graph = SurfaceMotionGraph.from_dict(trans.group.attrs["graph"])
    graph.params["histogram"] = dict(hist.group.attrs["resolved"])
    return graph, sim.group, [hist, sim, trans]


def export_similarity(sim, out, *, angles=None) -> int:
    """Write a similarity stage's ``(N, N) float32`` matrix to ``out`` (.npy) and, with
    ``angles``, the best rotation about y of every pair (radians, float32); returns N."""
    from pathlib import Path

    from surfanim.outputs import atomic_file
    from surfanim.shape.similarity import shift_to_angle

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # Both files or neither: each is written under a temporary name, renamed at the end.
    with atomic_file(out) as tmp_dist, contextlib.ExitStack() as more:
        with open(tmp_dist, "wb") as fh:
            np.save(fh, np.asarray(sim["dist"][...]))
        if angles:
            tmp_angles = more.enter_context(atomic_file(angles))
            with open(tmp_angles, "wb") as fh:
                np.save(fh, shift_to_angle(sim["shift"][...], int(sim.attrs["fine_bins"])).astype(np.float32))
    return int(sim["dist"].shape[0])
