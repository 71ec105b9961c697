"""``surfanim synthesize``: key-frames and targets in, a new motion with its exports, video and
report out. Everything is checked before any work starts, and the output folder appears only
when complete (it is assembled beside ``out`` and renamed into place)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from surfanim.errors import InputError, ParameterError
from surfanim.files import check_name, check_output
from surfanim.outputs import result_folder
from surfanim.solvers import Solver
from surfanim.synthesis.concat import is_blendable
from surfanim.synthesis.plan import (
    Interval,
    ground_steps,
    miss_warnings,
    misses_distance,
    plan_path,
    reach_warnings,
    window_warnings,
)
from surfanim.tolerances import STORE_FRAME_CHUNK
from surfanim.wording import plural

CENTROIDS_ALGORITHM = 1

#: The synthesized frames while they are written (inside the staged result folder).
SCRATCH = ".frames.zarr"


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
    camera=None,
    bar=None,
    log=print,
    warn=None,
) -> dict:
    """Plan, synthesize, measure and write a new motion as a result folder.

    See ``docs/synthesis.md``. The output, name, weights, targets and key-frames' sequences
    are checked before any work starts; the folder appears only when complete.

    Parameters
    ----------
    store : Store
        The database.
    keys : list of (str, int)
        Key-frames ``(sequence, frame)``, at least two, in play order.
    intervals : list of Interval
        One per consecutive pair of ``keys``: its distance (metres) and frame targets.
    out : path
        The result folder: ``store/``, ``NAME.glb``, ``NAME.usdc``, ``animation.mp4``,
        ``path.png``, ``report.json`` (and ``animation_4dvt.mp4`` with ``four_dvt``).
    w_dist, w_time : float
        Cost per metre of distance error and per frame of time error.
    solver : {"label", "milp"}
        A key of ``surfanim.solvers.SOLVERS``.
    name : str
        The new sequence's name (a plain file name).
    video : bool
        Whether to render ``animation.mp4``.
    width, height : int
        Video size, pixels.
    replace : bool
        Overwrite ``out`` if it is not empty.
    graph : SurfaceMotionGraph, optional
        Default: :func:`~surfanim.graph.build.build_graph` of ``store`` (cached stages).
    four_dvt : bool
        Also the 4D Video Textures video (needs one connectivity along the path).
    view_size : int
        Capture image size of the 4D Video Textures, pixels.
    camera : {"follow", "fixed", "orbit"} or path, optional
        The 4D Video Textures' viewpoint, as ``render --camera`` (default a swinging follow).
    bar : callable, optional
        A progress-bar factory like :func:`surfanim.progress.bar` (the default).
    log : callable
        ``log(message)`` for notes.
    warn : callable, optional
        ``warn(line)`` for the one-line warnings (also in the report's ``warnings``): targets
        out of reach or missed by more than 10 %, an interval no path of whole blend windows
        joins, and each hard change (a cut, or a velocity jump over ``JUMP_FLAG_FACTOR`` times
        the baseline) by its output frame; default ``log``.

    Returns
    -------
    dict
        The report (also written as ``report.json``): keys, segments, transitions, achieved
        and target figures, cost, per-interval details, solver, quality and timings.

    Raises
    ------
    InputError
        ``out`` not empty without ``replace``, ``name`` not a plain file name, a bad target,
        an empty graph, anything :func:`~surfanim.synthesis.plan.plan_path` refuses,
        ``four_dvt`` on a path without one connectivity, or sequences of different frame rates
        (``FrameRateMismatchError``).
    ParameterError
        ``w_dist`` is negative or ``w_time`` not positive.
    UnknownSequenceError
        A key-frame names a sequence the store does not hold.
    NoPathError
        A key-frame lies outside its sequence, or no path joins two consecutive ones.
    """
    from surfanim.synthesis.concat import concatenate
    from surfanim.synthesis.quality import hard_change_warnings, quality_report

    if bar is None:
        from surfanim.progress import bar
    warn = log if warn is None else warn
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
    check_keys(store, keys)
    wanted = [iv.frames for iv in intervals]
    if all(f is not None for f in wanted):  # the length is known before the search: refuse at once
        check_synthesis_budget(store, sum(wanted) - (len(wanted) - 1), out, "lower --frames")  # type: ignore[arg-type]
    from surfanim.data.timing import common_rate

    common_rate({e.name: e.fps for e in store.entries}, str(store.path))
    timings = {}
    t = time.perf_counter()
    if graph is None:
        from surfanim.graph.build import build_graph

        graph, _, _ = build_graph(store, bar=bar)
    timings["graph"] = time.perf_counter() - t
    if not graph.sequences:
        raise InputError(f"{store.path}: the motion graph is empty")
    if not graph.params.get("transitions", {}).get("across_characters", False):
        from surfanim.data.store import characters

        who = characters(store.entries)
        for (a, fa), (b, fb) in zip(keys, keys[1:], strict=False):
            if who[a] != who[b]:
                raise InputError(
                    f"--key {a}:{fa} and --key {b}:{fb} show different characters ({who[a]} and {who[b]}): no "
                    "transition joins them (graph --across-characters allows it)"
                )
    outside = [f"{s}:{f}" for s, f in keys if s not in graph.names]
    if outside:
        raise InputError(f"--key {outside[0]}: its sequence is not among --sequences {','.join(graph.names)}")
    t = time.perf_counter()
    steps = database_steps(store)
    timings["steps"] = time.perf_counter() - t
    t = time.perf_counter()
    plan = plan_path(graph, steps, keys, intervals, w_dist=w_dist, w_time=w_time, solver=solver)
    timings["solve"] = time.perf_counter() - t
    log(
        f"path: {plural(len(plan.segments), 'segment')}, {plural(len(plan.transitions), 'transition')}, "
        f"{plural(plan.frames, 'frame')}, "
        f"{plan.distance:.2f} m, cost {plan.cost['total']:.4f} ({solver}, {timings['solve']:.2f} s)"
    )
    warnings = reach_warnings(plan, {n: steps[n] for n in graph.names}) + window_warnings(plan) + miss_warnings(plan)
    for line in warnings:
        warn(line)
    check_synthesis_budget(store, plan.frames, out, "lower --frames or --distance, or synthesize it in shorter pieces")
    with result_folder(out, log=log) as folder:
        t = time.perf_counter()
        seqs = {s: store.load_sequence(s) for s in {seg.sequence for seg in plan.segments}}
        frames_out = None
        if is_blendable(plan, seqs):  # one connectivity: the frames stream to disk, not to memory
            import zarr

            n_vertices = seqs[plan.segments[0].sequence].n_vertices
            n_frames = sum(s.n_frames for s in plan.segments)
            frames_out = zarr.create_array(
                store=str(folder.path / SCRATCH),
                shape=(n_frames, n_vertices, 3),
                dtype="float32",
                chunks=(STORE_FRAME_CHUNK, n_vertices, 3),
                compressors=None,  # read back once or twice, then deleted: not worth compressing
            )
        with bar(None, "blend", unit="frame") as step:
            seq, details = concatenate(plan, seqs, name=name, progress=step, out=frames_out)
        timings["synthesis"] = time.perf_counter() - t
        centroids = seq.centroids()
        # The output's root is held where it plays an in-place clip, as the plan's is.
        still = {n for n, st in steps.items() if not st.any()}
        quality, velocity_changes = quality_report(seq, details, plan, centroids, still=still)
        # Every cut and every jump over JUMP_FLAG_FACTOR x the baseline, by output frame.
        hard = hard_change_warnings(quality, blendable=seq.consistent_topology)
        for line in hard:
            warn(line)
        warnings += hard
        distances = [iv.distance for iv in intervals if iv.distance is not None]
        frame_counts = [iv.frames for iv in intervals if iv.frames is not None]
        target = {
            "distance": sum(distances) if len(distances) == len(intervals) else None,
            # consecutive intervals share their key-frame
            "frames": (sum(frame_counts) - (len(intervals) - 1)) if len(frame_counts) == len(intervals) else None,
        }
        measured = quality["distance_root"]
        if (
            target["distance"] is not None
            and misses_distance(measured, target["distance"])
            and misses_distance(measured, plan.distance)
        ):
            # The plan sums the source frames' root steps; the placed, blended output can differ
            # (where the plan itself misses, reach_warnings or miss_warnings said so).
            line = (
                f"warning: the synthesized motion's root covers {measured:.2f} m for {target['distance']:g} m "
                f"asked ({plan.distance:.2f} m planned)"
            )
            warn(line)
            warnings.append(line)
        report = {
            "keys": [f"{k[0]}:{k[1]}" for k in keys],
            "segments": [s.to_dict() for s in plan.segments],
            "transitions": [
                {k: row[k] for k in ("from", "m", "to", "n", "L", "L_blend", "cost", "method", "output_frame")}
                for row in (d.to_dict() for d in details)
            ],
            # distance: the plan's (the sum of the source frames' root steps); measured on the
            # synthesized surface: its root trajectory and its net start-to-end displacement.
            "achieved": {
                "distance": plan.distance,
                "frames": plan.frames,
                "distance_planned": plan.distance,
                "distance_measured": quality["distance_root"],
                "net_displacement": quality["net_displacement"],
            },
            "target": target,
            "cost": plan.cost,
            "weights": {"w_dist": w_dist, "w_time": w_time},
            "intervals": plan.intervals,
            "solver": {"name": solver, "seconds": timings["solve"]},
            "graph": {"sequences": graph.names, "transitions": len(graph.transitions), "params": graph.params},
            "quality": quality,
            "timings": timings,
            "blending": "non-linear" if seq.consistent_topology else "cut (no shared connectivity: 3D video)",
            "warnings": [w.removeprefix("warning: ") for w in warnings],
        }
        if not seq.consistent_topology:
            log("note: the path's sequences do not share one connectivity (3D video): transitions are cuts, not blends")
        captures = per_frame = None
        if four_dvt:
            from surfanim.appearance.texture import captures_for, frames_needed
            from surfanim.studio.capture import is_studio, studio_capture
            from surfanim.synthesis.sources import frame_sources

            if not seq.consistent_topology:
                raise InputError("--4dvt needs 4D video (one connectivity): the path's sequences have none")
            per_frame = frame_sources(plan.segments, details, {name: s.n_frames for name, s in seqs.items()})
            captures = captures_for(
                store,
                frames_needed(per_frame),
                seqs,
                size=view_size,
                bar=bar,
                log=log,
                make_missing=studio_capture,
                makes=is_studio,
            )

        def draw_path(path):
            from surfanim.synthesis.plots import plot_synthesis  # matplotlib: the optional 'plot' extra

            plot_synthesis(centroids, plan.segments, quality, velocity_changes, path)

        folder.add_sequence(seq)
        folder.add_picture("path.png", draw_path)
        if video:
            timings["render"] = folder.add_video(seq, width=width, height=height, bar=bar)
        if captures is not None:
            from surfanim.appearance.texture import write_4dvt

            assert per_frame is not None  # set with captures
            report["4dvt"] = write_4dvt(
                folder.path,
                seq.vertices,
                seq.faces,
                per_frame,
                captures,
                seqs,
                size=view_size,
                fps=seq.fps,
                bar=bar,
                camera=camera,
            )
        folder.add_report(report)
        if frames_out is not None:  # in store/ now; the scratch copy goes before the rename
            import shutil

            shutil.rmtree(folder.path / SCRATCH)
    return report
