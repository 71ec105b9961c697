"""Building a Surface Motion Graph from a store, reusing every cached stage.

histograms -> similarity matrix -> transitions -> graph. Each stage's result is a derived
group of the store keyed by its parameters and the key of its input (the database's content
hash for the histograms), so an unchanged rerun reads everything from the store and any
change recomputes exactly what depends on it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from surfanim.graph.motion_graph import SurfaceMotionGraph
from surfanim.graph.transitions import TransitionParams, find_transitions
from surfanim.shape.histogram import HistogramParams, database_histograms


#: Bumped whenever a stage's algorithm changes, so results of older code are never reused.
ALGORITHM = {"histograms": 2, "similarity": 1, "graph": 2}


@dataclass
class StageInfo:
    name: str
    cached: bool
    seconds: float


class _Sequences:
    """Re-iterable view of a store's sequences, loaded one at a time (bounded memory)."""

    def __init__(self, store):
        self.store = store

    def __iter__(self):
        for name in self.store.sequence_names:
            yield self.store.load_sequence(name)

    @property
    def n_frames(self) -> int:
        return sum(e["frames"] for e in self.store.manifest["sequences"])


def _key(store, kind: str) -> str:
    return store.manifest["derived"][kind]["key"]


def histograms_stage(store, params: HistogramParams, bar):
    inputs = [store.content_hash]
    key = {**params.to_dict(), "algorithm": ALGORITHM["histograms"]}
    found = store.find_derived("histograms", key, inputs)
    if found is not None:
        return found, True
    seqs = _Sequences(store)
    with bar(seqs.n_frames, "histograms") as step:
        hist, resolved, volumes = database_histograms(seqs, params, progress=step)
    with store.write_derived("histograms", key, inputs) as g:
        g.create_array("hist", data=hist, chunks=(min(len(hist), 4096),) + hist.shape[1:])
        g.create_array("volumes", data=volumes)
        g.attrs["resolved"] = resolved.to_dict()
    return store.find_derived("histograms", key, inputs), False


def similarity_stage(store, hist_group, *, sub: int, scheduler: str | None, block: int, bar):
    inputs = [_key(store, "histograms")]
    params = {"sub": sub, "block": block, "algorithm": ALGORITHM["similarity"]}
    found = store.find_derived("similarity", params, inputs)
    if found is not None:
        return found, True
    hist = hist_group["hist"]
    n = hist.shape[0]
    from surfanim.shape.similarity import rotation_invariant_mean, similarity_matrix

    with store.write_derived("similarity", params, inputs) as g:
        chunks = (min(block, n), min(block, n))
        dist = g.create_array("dist", shape=(n, n), dtype="float32", chunks=chunks)
        shift = g.create_array("shift", shape=(n, n), dtype="int16", chunks=chunks)
        g.attrs["fine_bins"] = int(hist.shape[3])
        n_blocks = -(-n // block)
        with bar(n_blocks * (n_blocks + 1) // 2, "similarity", unit="block") as step:
            if scheduler not in (None, "local"):
                try:
                    import dask  # noqa: F401
                except ImportError:
                    if scheduler != "threads":
                        from surfanim.errors import InputError

                        raise InputError("--scheduler needs the 'dask' extra: pip install 'surfanim[dask]'") from None
                    scheduler = "local"  # dask's local threads were only the default
            if scheduler in (None, "local"):
                similarity_matrix(hist[...], sub, block=block, out_dist=dist, out_shift=shift, progress=step)
            else:
                from surfanim.shape.distributed import similarity_dask

                mean = rotation_invariant_mean(hist[...])  # the tasks centre their blocks on it
                similarity_dask(str(hist_group.store.root), str(g.store.root), mean, sub, n, block,
                                scheduler=scheduler, progress=step)
    return store.find_derived("similarity", params, inputs), False


def transitions_stage(store, sim_group, params: TransitionParams, bar):
    inputs = [_key(store, "similarity")]
    key = {**params.to_dict(), "algorithm": ALGORITHM["graph"]}
    found = store.find_derived("graph", key, inputs)
    if found is not None:
        return SurfaceMotionGraph.from_dict(found.attrs["graph"]), True
    entries = store.manifest["sequences"]
    names = [e["name"] for e in entries]
    offsets = np.concatenate([[0], np.cumsum([e["frames"] for e in entries])])
    fine = int(sim_group.attrs["fine_bins"])
    with bar(len(names) ** 2, "transitions", unit="pair") as step:
        trans = find_transitions(sim_group["dist"], sim_group["shift"], offsets, names, params, fine, progress=step)
    graph = SurfaceMotionGraph([{"name": e["name"], "frames": e["frames"]} for e in entries], trans,
                               {"transitions": params.to_dict()})
    with store.write_derived("graph", key, inputs) as g:
        g.attrs["graph"] = graph.to_dict()
    return graph, False


def build_graph(store, *, histogram: HistogramParams = HistogramParams(), transitions: TransitionParams = TransitionParams(),
                scheduler: str | None = "threads", block: int = 1024, bar=None):
    """Histograms, similarity matrix and transitions of ``store``, each reused when cached.

    scheduler : ``"threads"`` (dask's local threaded scheduler), ``"local"`` (plain in-process
        loop), or a dask.distributed scheduler address such as ``"tcp://10.0.0.5:8786"``.
    Returns ``(graph, similarity_group, stages)``.
    """
    if bar is None:
        from surfanim.progress import bar as _bar

        bar = _bar
    if not store.sequence_names:
        from surfanim.errors import InputError

        raise InputError(f"{store.path}: the database has no sequences")
    stages = []
    t = time.perf_counter()
    hist, cached = histograms_stage(store, histogram, bar)
    stages.append(StageInfo("histograms", cached, time.perf_counter() - t))
    t = time.perf_counter()
    sim, cached = similarity_stage(store, hist, sub=histogram.sub, scheduler=scheduler, block=block, bar=bar)
    stages.append(StageInfo("similarity", cached, time.perf_counter() - t))
    t = time.perf_counter()
    graph, cached = transitions_stage(store, sim, transitions, bar)
    stages.append(StageInfo("transitions", cached, time.perf_counter() - t))
    graph.params["histogram"] = dict(hist.attrs["resolved"])
    return graph, sim, stages


def export_similarity(sim, out, *, angles=None) -> int:
    """Write a similarity stage's ``(N, N) float32`` matrix to ``out`` (.npy) and, with
    ``angles``, the best rotation about y of every pair (radians, float32); returns N."""
    from pathlib import Path

    from surfanim.shape.similarity import shift_to_angle

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.save(out, np.asarray(sim["dist"][...]))
    if angles:
        np.save(angles, shift_to_angle(sim["shift"][...], int(sim.attrs["fine_bins"])).astype(np.float32))
    return int(sim["dist"].shape[0])
