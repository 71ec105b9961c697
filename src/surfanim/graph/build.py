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

from surfanim.data.store import StageResult, characters
from surfanim.errors import InputError, ParameterError
from surfanim.graph.motion_graph import SurfaceMotionGraph
from surfanim.graph.transitions import TransitionParams, find_transitions
from surfanim.memory import check_memory
from surfanim.shape.histogram import HistogramParams, database_histograms

#: Bumped whenever a stage's algorithm changes, so results of older code are never reused.
ALGORITHM = {"histograms": 6, "similarity": 3, "graph": 6}


class _Sequences:
    """Re-iterable view of a store's sequences, loaded one at a time (bounded memory)."""

    def __init__(self, store):
        self.store = store

    def __iter__(self):
        for name in self.store.sequence_names:
            yield self.store.load_sequence(name)

    @property
    def n_frames(self) -> int:
        return sum(e.frames for e in self.store.entries)


def histograms_stage(store, params: HistogramParams, bar) -> StageResult:
    """Shape histograms of every frame of ``store``, cached as its ``histograms`` stage.

    Parameters
    ----------
    store : Store
        The database; its sequences are loaded one at a time.
    params : HistogramParams
        Bins and rotation step; ``voxel`` and ``radius`` (metres) are chosen from the data
        when None.
    bar : callable
        A progress-bar factory like :func:`surfanim.progress.bar`.

    Returns
    -------
    StageResult
        Its group holds ``hist (N, shells, theta, phi * sub) float32`` (N frames in global
        order), ``volumes (N,)`` in m^3, the canonical ``headings (N,)`` in radians (the
        histograms are of the frames turned by minus these) and, in the attrs, the
        ``resolved`` parameters.

    Raises
    ------
    ParameterError
        The resolved voxel size or radius is not positive.
    StoreError
        A sequence cannot be read, the store is locked by another writer, or the result was
        replaced while written.
    """

    def compute(g):
        seqs = _Sequences(store)
        with bar(seqs.n_frames, "histograms") as step:
            hist, resolved, volumes, headings = database_histograms(seqs, params, progress=step)
        g.create_array("hist", data=hist, chunks=(min(len(hist), 4096),) + hist.shape[1:])
        g.create_array("volumes", data=volumes)
        g.create_array("headings", data=headings)
        g.attrs["resolved"] = resolved.to_dict()

    return store.stage("histograms", params.to_dict(), [store.content_hash], ALGORITHM["histograms"], compute)


def check_histogram_memory(n: int, params: HistogramParams, block: int, scheduler: str | None) -> None:
    """Refuse histogram parameters whose arrays cannot fit, before any histogram is computed.

    The histograms of ``n`` frames take ``n * shells * theta * phi * sub`` float32 (twice:
    computed, then stored), and the similarity in this process holds them beside two blocks'
    worth of products (the figure ``similarity_stage`` checks again with the real arrays).

    Raises
    ------
    MemoryLimitError
        With the figure and the options that lower it.
    """
    fine = float(params.bins * params.sub)
    need = 2.0 * 4.0 * n * fine
    if scheduler in (None, "local"):
        need += 24.0 * min(block, n) ** 2 * params.phi * params.sub
    shape = f"{params.shells}x{params.theta}x{params.phi * params.sub}"
    check_memory(need, f"shape histograms of {n} frames at {shape} bins", "lower --theta, --phi, --shells or --sub")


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
    """The rotation-invariant similarity matrix of the histograms, cached as a stage.

    Parameters
    ----------
    store : Store
        The database the histograms belong to.
    histograms : StageResult
        From :func:`histograms_stage`.
    sub : int
        Rotation search steps per azimuth bin (``HistogramParams.sub``).
    scheduler : str or None
        ``"threads"``, ``"local"`` or None (in-process, no dask), or a dask.distributed
        address; ``"threads"`` falls back to ``"local"`` when dask is missing.
    block : int
        Block (and zarr chunk) size in frames.
    bar : callable
        A progress-bar factory like :func:`surfanim.progress.bar`.

    Returns
    -------
    StageResult
        Its group holds ``dist (N, N) float32`` and the best shift ``shift (N, N) int16``
        (fine histogram bins, between canonical headings), in ``block``-square chunks, the
        frames' canonical ``headings (N,)`` radians (a pair's angle is
        :func:`~surfanim.shape.similarity.pair_angle`), and ``fine_bins`` in the attrs.

    Raises
    ------
    InputError
        A scheduler other than ``"threads"`` or ``"local"`` is asked for and dask is not
        installed.
    StoreError
        The store is locked by another writer, or the result was replaced while written.
    """
    from surfanim.shape.similarity import rotation_invariant_mean, similarity_matrix

    scheduler = _usable_scheduler(scheduler)
    hist_group = histograms.group

    def compute(g):
        hist = hist_group["hist"]
        n = hist.shape[0]
        if scheduler in (None, "local"):  # the histograms, and two blocks' worth of work, in memory
            check_memory(
                2.0 * hist.nbytes + 24.0 * block * block * hist.shape[-1],
                f"the similarity of {n} frames in this process",
                "give --scheduler for dask, or a smaller --block",
            )
        chunks = (min(block, n), min(block, n))
        dist = g.create_array("dist", shape=(n, n), dtype="float32", chunks=chunks)
        shift = g.create_array("shift", shape=(n, n), dtype="int16", chunks=chunks)
        g.attrs["fine_bins"] = int(hist.shape[3])
        g.create_array("headings", data=np.asarray(hist_group["headings"][...], np.float64))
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
    """Transitions found on the similarity matrix, cached as the ``graph`` stage.

    Parameters
    ----------
    store : Store
        The database (its sequence names and frame counts).
    similarity : StageResult
        From :func:`similarity_stage`.
    params : TransitionParams
        Blend windows, transitions kept per pair, shortest loop.
    bar : callable
        A progress-bar factory like :func:`surfanim.progress.bar`.

    Returns
    -------
    StageResult
        Its attrs hold ``graph``, the :class:`SurfaceMotionGraph` as a JSON dict; a cyclic
        sequence's entry there has its ``cycle`` (period in frames, see
        :func:`~surfanim.graph.transitions.wrap_loop`). The sequences' declared ``cyclic``
        flags (``ingest --cyclic``) are part of the stage's key.

    Raises
    ------
    StoreError
        The store is locked by another writer, or the result was replaced while written.
    """
    entries = store.entries
    declared = {e.name: e.cyclic for e in entries if e.cyclic is not None}
    frames = {e.name: e.frames for e in entries}

    def compute(g):
        names = [e.name for e in entries]
        offsets = np.concatenate([[0], np.cumsum([e.frames for e in entries])])
        sim = similarity.group
        fine = int(sim.attrs["fine_bins"])
        n = int(offsets[-1])
        # The whole matrix, its shifts and the filtering's temporaries are held at once.
        check_memory(4.0 * 6 * n * n, f"finding transitions among {n} frames", "ingest fewer or shorter sequences")
        with bar(len(names) ** 2, "transitions", unit="pair") as step:
            of = characters(entries)
            who = [of[e.name] for e in entries]
            # One performer never turns into another unless asked (different bodies, same cost scale).
            allowed = None if params.across_characters else np.equal.outer(who, who)
            trans = find_transitions(
                sim["dist"],
                sim["shift"],
                offsets,
                names,
                params,
                fine,
                allowed=allowed,
                headings=sim["headings"][...],
                cyclic=declared,
                progress=step,
            )
        cycles = {t.source: t.m - t.n for t in trans if t.is_loop and t.m == frames[t.source] - 1 and t.n <= 0}
        sequences = [
            {"name": e.name, "frames": e.frames, **({"cycle": cycles[e.name]} if e.name in cycles else {})}
            for e in entries
        ]
        graph = SurfaceMotionGraph(sequences, trans, {"transitions": params.to_dict()})
        g.attrs["graph"] = graph.to_dict()

    key = {**params.to_dict(), "cyclic": declared}
    return store.stage("graph", key, [similarity.key], ALGORITHM["graph"], compute)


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
    bar : callable, optional
        A progress-bar factory like :func:`surfanim.progress.bar` (the default).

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
    FrameRateMismatchError
        The store's sequences have different frame rates (an InputError).
    ParameterError
        ``block`` is not positive, or the resolved voxel size or radius is not.
    StoreError
        The store is locked by another writer, or a result was replaced while written.
    """
    if bar is None:
        from surfanim.progress import bar
    if not store.sequence_names:
        raise InputError(f"{store.path}: the database has no sequences")
    if block <= 0:
        raise ParameterError(f"block must be positive, got {block}", "block")
    from surfanim.data.timing import common_rate

    # Transitions join frames of one clock (a 5 fps clip among 25 fps ones would jump 5x).
    common_rate({e.name: e.fps for e in store.entries}, str(store.path))
    check_histogram_memory(_Sequences(store).n_frames, histogram, block, scheduler)
    hist = histograms_stage(store, histogram, bar)
    sim = similarity_stage(store, hist, sub=histogram.sub, scheduler=scheduler, block=block, bar=bar)
    trans = transitions_stage(store, sim, transitions, bar)
    graph = SurfaceMotionGraph.from_dict(trans.group.attrs["graph"])
    graph.params["histogram"] = dict(hist.group.attrs["resolved"])
    return graph, sim.group, [hist, sim, trans]


def export_similarity(sim, out, *, angles=None) -> int:
    """Write a similarity stage's matrix, and optionally its best angles, as .npy files.

    Parameters
    ----------
    sim : zarr.Group
        A similarity stage's group (``dist``, ``shift``, ``fine_bins``), as
        :func:`build_graph` returns it.
    out : path
        Where the ``(N, N) float32`` matrix goes (.npy); missing folders are made.
    angles : path, optional
        Where the best rotation about y of every pair goes, ``(N, N) float32`` radians.

    Returns
    -------
    int
        N, the number of frames.
    """
    from pathlib import Path

    from surfanim.files import atomic_file
    from surfanim.shape.similarity import pair_angle

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # Both files or neither: each is written under a temporary name, renamed at the end.
    with atomic_file(out) as tmp_dist, contextlib.ExitStack() as more:
        with open(tmp_dist, "wb") as fh:
            np.save(fh, np.asarray(sim["dist"][...]))
        if angles:
            tmp_angles = more.enter_context(atomic_file(angles))
            with open(tmp_angles, "wb") as fh:
                h = np.asarray(sim["headings"][...], np.float64)
                angle = pair_angle(sim["shift"][...], int(sim.attrs["fine_bins"]), h[:, None], h[None, :])
                np.save(fh, angle.astype(np.float32))
    return int(sim["dist"].shape[0])
