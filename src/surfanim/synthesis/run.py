"""``surfanim synthesize``: key-frames and targets in, a new motion with its exports, video and
report out. Everything is checked before any work starts, and the output folder appears only
when complete (it is assembled beside ``out`` and renamed into place)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from surfanim.errors import InputError, ParameterError
from surfanim.outputs import check_name, check_output, result_folder
from surfanim.solvers import Solver
from surfanim.synthesis.plan import Interval, ground_steps, plan_path

CENTROIDS_ALGORITHM = 1


def database_steps(store, bar=None) -> dict[str, np.ndarray]:
    """Per sequence ``(F,)`` ground distance frame to frame of the surface centroid, cached in
    the store (keyed by its content hash)."""

    def compute(g):
        for name in store.sequence_names:
            g.create_array(name, data=store.load_sequence(name).centroids())

    found = store.stage("centroids", {}, [store.content_hash], CENTROIDS_ALGORITHM, compute).group
    return {name: ground_steps(np.asarray(found[name][...])) for name in store.sequence_names}


def synthesize(
    store,
    keys: list[tuple[str, int]],
    intervals: list[Interval],
    out: str | Path,
    *,
    w_dist: float = 1 / 0.3,
    w_time: float = 1 / 10,
    solver: Solver = "label",
    name: str = "synthesis",
    video: bool = True,
    width: int = 640,
    height: int = 480,
    replace: bool = False,
    graph=None,
    four_dvt: bool = False,
    view_size: int = 384,
    bar=None,
    log=print,
) -> dict:
    """Plan, synthesize, measure and write (see ``docs/synthesis.md``); returns the report."""
    from surfanim.synthesis.concat import concatenate
    from surfanim.synthesis.quality import quality_report

    if bar is None:
        from surfanim.progress import bar
    out = Path(out)
    check_output(out, replace)
    check_name(name)
    if not (w_dist >= 0 and w_time > 0):
        raise ParameterError(f"w_dist must be >= 0 and w_time > 0, got {w_dist} and {w_time}", "w_dist", "w_time")
    for iv in intervals:
        if iv.distance is not None and not (np.isfinite(iv.distance) and iv.distance >= 0):
            raise InputError(f"--distance must be a non-negative number of metres, got {iv.distance}")
        if iv.frames is not None and iv.frames < 1:
            raise InputError(f"--frames must be at least 1, got {iv.frames}")
    store.require([seq for seq, _ in keys], option="--key")
    timings = {}
    t = time.perf_counter()
    if graph is None:
        from surfanim.graph.build import build_graph

        graph, _, _ = build_graph(store, bar=bar)
    timings["graph"] = time.perf_counter() - t
    if not graph.sequences:
        raise InputError(f"{store.path}: the motion graph is empty")
    t = time.perf_counter()
    steps = database_steps(store)
    timings["steps"] = time.perf_counter() - t
    t = time.perf_counter()
    plan = plan_path(graph, steps, keys, intervals, w_dist=w_dist, w_time=w_time, solver=solver)
    timings["solve"] = time.perf_counter() - t
    log(
        f"path: {len(plan.segments)} segments, {len(plan.transitions)} transitions, {plan.frames} frames, "
        f"{plan.distance:.2f} m, cost {plan.cost['total']:.4f} ({solver}, {timings['solve']:.2f} s)"
    )
    t = time.perf_counter()
    seqs = {s: store.load_sequence(s) for s in {seg.sequence for seg in plan.segments}}
    with bar(None, "blend", unit="frame") as step:
        seq, details = concatenate(plan, seqs, name=name, progress=step)
    timings["synthesis"] = time.perf_counter() - t
    centroids = seq.centroids()
    quality, velocity_changes = quality_report(seq, details, plan, centroids)
    distances = [iv.distance for iv in intervals if iv.distance is not None]
    frame_counts = [iv.frames for iv in intervals if iv.frames is not None]
    target = {
        "distance": sum(distances) if len(distances) == len(intervals) else None,
        # consecutive intervals share their key-frame
        "frames": (sum(frame_counts) - (len(intervals) - 1)) if len(frame_counts) == len(intervals) else None,
    }
    report = {
        "keys": [f"{k[0]}:{k[1]}" for k in keys],
        "segments": [s.to_dict() for s in plan.segments],
        "transitions": [
            {k: row[k] for k in ("from", "m", "to", "n", "L", "L_blend", "cost", "method", "output_frame")}
            for row in (d.to_dict() for d in details)
        ],
        "achieved": {"distance": plan.distance, "frames": plan.frames},
        "target": target,
        "cost": plan.cost,
        "weights": {"w_dist": w_dist, "w_time": w_time},
        "intervals": plan.intervals,
        "solver": {"name": solver, "seconds": timings["solve"]},
        "quality": quality,
        "timings": timings,
        "blending": "non-linear" if seq.consistent_topology else "cut (no shared connectivity: 3D video)",
    }
    if not seq.consistent_topology:
        log("note: the path's sequences do not share one connectivity (3D video): transitions are cuts, not blends")
    captures = per_frame = None
    if four_dvt:
        from surfanim.appearance.texture import captures_for, frames_needed
        from surfanim.studio.capture import studio_capture
        from surfanim.synthesis.sources import frame_sources

        if not seq.consistent_topology:
            raise InputError("--4dvt needs 4D video (one connectivity): the path's sequences have none")
        per_frame = frame_sources(plan.segments, details)
        captures = captures_for(
            store, frames_needed(per_frame), seqs, size=view_size, bar=bar, log=log, make_missing=studio_capture
        )

    def draw_path(path):
        from surfanim.synthesis.plots import plot_synthesis  # matplotlib: the optional 'plot' extra

        plot_synthesis(centroids, plan.segments, quality, velocity_changes, path)

    with result_folder(out, log=log) as folder:
        folder.add_sequence(seq)
        folder.add_picture("path.png", draw_path)
        if video:
            timings["render"] = folder.add_video(seq, width=width, height=height, bar=bar)
        if captures is not None:
            from surfanim.appearance.texture import write_4dvt

            assert per_frame is not None  # set with captures
            report["4dvt"] = write_4dvt(
                folder.path, seq.vertices, seq.faces, per_frame, captures, seqs, size=view_size, fps=seq.fps, bar=bar
            )
        folder.add_report(report)
    return report
