"""``surfanim synthesize``: key-frames and targets in, a new motion with its exports, video and
report out. Everything is checked before any work starts, and the output folder appears only
when complete (it is assembled beside the output and renamed into place)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from surfanim.errors import InputError, ParameterError
from surfanim.files import check_name, check_output
from surfanim.outputs import ResultFolder, result_folder
from surfanim.solvers import SOLVERS, Solver
from surfanim.synthesis.concat import TransitionBlend, is_blendable
from surfanim.synthesis.database import check_keys, check_synthesis_budget, database_steps
from surfanim.synthesis.plan import (
    Interval,
    Plan,
    miss_warnings,
    misses_distance,
    plan_path,
    reach_warnings,
    window_warnings,
)
from surfanim.tolerances import STORE_FRAME_CHUNK
from surfanim.wording import plural

__all__ = ["SynthesisRequest", "SynthesisResult", "run_synthesis"]

#: The synthesized frames while they are written (inside the staged result folder).
SCRATCH = ".frames.zarr"

#: The fields of each transition the report shows (a TransitionBlend's dict holds more).
REPORTED_TRANSITION = ("from", "m", "to", "n", "L", "L_blend", "cost", "method", "output_frame")


@dataclass(frozen=True)
class SynthesisRequest:
    """What to synthesize and where; checked when made.

    Attributes
    ----------
    keys : tuple of (str, int)
        Key-frames ``(sequence, frame)``, at least two, in play order.
    intervals : tuple of Interval
        One per consecutive pair of ``keys``: its distance (metres) and frame targets.
    out : Path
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
    four_dvt : bool
        Also the 4D Video Textures video (needs one connectivity along the path).
    view_size : int
        Capture image size of the 4D Video Textures, pixels.
    camera : {"follow", "fixed", "orbit"} or path, optional
        The 4D Video Textures' viewpoint, as ``render --camera`` (default a swinging follow).

    Raises
    ------
    ParameterError
        Fewer than two key-frames or not one interval per pair, ``w_dist`` negative or
        ``w_time`` not positive, a distance not a non-negative number, frames below 1, an
        unknown solver.
    InputError
        ``name`` is not a plain file name.

    Examples
    --------
    >>> from surfanim.app import SynthesisRequest
    >>> from surfanim.synthesis import Interval
    >>> SynthesisRequest((("stand", 0), ("hit", 45)), (Interval(distance=10.0),), "out/s").target
    {'distance': 10.0, 'frames': None}
    >>> SynthesisRequest((("stand", 0), ("hit", 45)), (Interval(frames=0),), "out/s")
    Traceback (most recent call last):
    ...
    surfanim.errors.ParameterError: frames must be at least 1, got 0
    """

    keys: tuple[tuple[str, int], ...]
    intervals: tuple[Interval, ...]
    out: Path
    w_dist: float = 1 / 0.3
    w_time: float = 1 / 10
    solver: Solver = "label"
    name: str = "synthesis"
    video: bool = True
    width: int = 640
    height: int = 480
    replace: bool = False
    four_dvt: bool = False
    view_size: int = 384
    camera: str | Path | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "keys", tuple((str(s), int(f)) for s, f in self.keys))
        object.__setattr__(self, "intervals", tuple(self.intervals))
        object.__setattr__(self, "out", Path(self.out))
        if len(self.keys) < 2 or len(self.intervals) != len(self.keys) - 1:
            raise ParameterError(
                f"keys must be at least two key-frames with one interval between each pair, got "
                f"{len(self.keys)} and {len(self.intervals)}",
                "keys",
            )
        check_name(self.name)
        if not (self.w_dist >= 0 and self.w_time > 0):
            raise ParameterError(
                f"w_dist must be >= 0 and w_time > 0, got {self.w_dist} and {self.w_time}", "w_dist", "w_time"
            )
        if self.solver not in SOLVERS:
            raise ParameterError(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}", "solver")
        for iv in self.intervals:
            if iv.distance is not None and not (np.isfinite(iv.distance) and iv.distance >= 0):
                raise ParameterError(f"distance must be a non-negative number of metres, got {iv.distance}", "distance")
            if iv.frames is not None and iv.frames < 1:
                raise ParameterError(f"frames must be at least 1, got {iv.frames}", "frames")

    @property
    def target(self) -> dict:
        """The whole motion's targets: ``distance`` (metres) and ``frames``, each None unless
        every interval has one (consecutive intervals share their key-frame)."""
        distances = [iv.distance for iv in self.intervals if iv.distance is not None]
        frames = [iv.frames for iv in self.intervals if iv.frames is not None]
        n = len(self.intervals)
        return {
            "distance": sum(distances) if len(distances) == n else None,
            "frames": (sum(frames) - (n - 1)) if len(frames) == n else None,
        }


@dataclass(frozen=True)
class SynthesisResult:
    """What a synthesis made.

    Attributes
    ----------
    request : SynthesisRequest
        What was asked.
    plan : Plan
        The path: segments, transitions, frames, metres and cost, per interval and in all.
    blends : tuple of TransitionBlend
        Per transition, how it was played (blend half-length, output frame, method).
    quality : dict
        :func:`~surfanim.synthesis.quality.quality_report` of the output.
    graph : dict
        The graph searched: ``sequences``, ``transitions`` (count) and ``params``.
    timings : dict
        Seconds per stage (``graph``, ``steps``, ``solve``, ``synthesis``, ``render``).
    warnings : tuple of str
        Every warning said, without its ``warning:`` prefix.
    blended : bool
        True where the path's sequences share one connectivity (transitions blended, not cut).
    four_dvt : dict or None
        The 4D Video Textures' figures, with ``four_dvt``.
    files : tuple of str or None
        The result folder's files (set when the report is written).
    """

    request: SynthesisRequest
    plan: Plan
    blends: tuple[TransitionBlend, ...]
    quality: dict
    graph: dict
    timings: dict
    warnings: tuple[str, ...]
    blended: bool
    four_dvt: dict | None = None
    files: tuple[str, ...] | None = None

    @property
    def distance_measured(self) -> float:
        """Metres the synthesized surface's root covers."""
        return float(self.quality["distance_root"])

    def to_json(self) -> dict:
        """The report (``report.json``): keys, segments, transitions, achieved and target
        figures, cost, per-interval details, solver, graph, quality, timings and warnings."""
        rq, plan = self.request, self.plan
        report = {
            "keys": [f"{s}:{f}" for s, f in rq.keys],
            "segments": [s.to_dict() for s in plan.segments],
            "transitions": [{k: row[k] for k in REPORTED_TRANSITION} for row in (b.to_dict() for b in self.blends)],
            # distance: the plan's (the sum of the source frames' root steps); measured on the
            # synthesized surface: its root trajectory and its net start-to-end displacement.
            "achieved": {
                "distance": plan.distance,
                "frames": plan.frames,
                "distance_planned": plan.distance,
                "distance_measured": self.quality["distance_root"],
                "net_displacement": self.quality["net_displacement"],
            },
            "target": rq.target,
            "cost": plan.cost,
            "weights": {"w_dist": rq.w_dist, "w_time": rq.w_time},
            "intervals": plan.intervals,
            "solver": {"name": rq.solver, "seconds": self.timings["solve"]},
            "graph": self.graph,
            "quality": self.quality,
            "timings": self.timings,
            "blending": "non-linear" if self.blended else "cut (no shared connectivity: 3D video)",
            "warnings": list(self.warnings),
        }
        if self.four_dvt is not None:
            report["4dvt"] = self.four_dvt
        if self.files is not None:
            report["outputs"] = list(self.files)
        return report


def run_synthesis(store, request: SynthesisRequest, *, graph=None, bar=None, log=print, warn=None) -> SynthesisResult:
    """Plan, synthesize, measure and write a new motion as a result folder.

    See ``docs/synthesis.md``. The output, the key-frames and what the output would need of
    memory and disk are checked before any work starts; the folder appears only when complete.

    Parameters
    ----------
    store : Store
        The database.
    request : SynthesisRequest
        What to synthesize and where.
    graph : SurfaceMotionGraph, optional
        Default: :func:`~surfanim.graph.build.build_graph` of ``store`` (cached stages).
    bar : callable, optional
        A progress-bar factory like :func:`surfanim.progress.bar` (the default).
    log : callable
        ``log(message)`` for notes.
    warn : callable, optional
        ``warn(line)`` for the one-line warnings (also in the result's ``warnings``): targets
        out of reach or missed by more than 10 %, an interval no path of whole blend windows
        joins, and each hard change (a cut, or a velocity jump over ``JUMP_FLAG_FACTOR`` times
        the baseline) by its output frame; default ``log``.

    Returns
    -------
    SynthesisResult
        What was made; its ``to_json()`` is ``report.json``.

    Raises
    ------
    InputError
        ``out`` not empty without ``replace``, an empty graph, key-frames of different
        characters or outside the graph's sequences, anything
        :func:`~surfanim.synthesis.plan.plan_path` refuses, ``four_dvt`` on a path without
        one connectivity, or sequences of different frame rates (``FrameRateMismatchError``).
    UnknownSequenceError
        A key-frame names a sequence the store does not hold.
    NoPathError
        A key-frame lies outside its sequence, or no path joins two consecutive ones.
    MemoryLimitError
        The output would not fit in memory or on disk.
    """
    if bar is None:
        from surfanim.progress import bar
    warn = log if warn is None else warn
    rq = request
    _check_before_work(store, rq)
    timings: dict = {}
    t = time.perf_counter()
    if graph is None:
        from surfanim.graph.build import build_graph

        graph, _, _ = build_graph(store, bar=bar)
    timings["graph"] = time.perf_counter() - t
    _check_graph_keys(store, graph, rq.keys)
    t = time.perf_counter()
    steps = database_steps(store)
    timings["steps"] = time.perf_counter() - t
    t = time.perf_counter()
    plan = plan_path(
        graph, steps, list(rq.keys), list(rq.intervals), w_dist=rq.w_dist, w_time=rq.w_time, solver=rq.solver
    )
    timings["solve"] = time.perf_counter() - t
    log(
        f"path: {plural(len(plan.segments), 'segment')}, {plural(len(plan.transitions), 'transition')}, "
        f"{plural(plan.frames, 'frame')}, "
        f"{plan.distance:.2f} m, cost {plan.cost['total']:.4f} ({rq.solver}, {timings['solve']:.2f} s)"
    )
    warnings = reach_warnings(plan, {n: steps[n] for n in graph.names}) + window_warnings(plan) + miss_warnings(plan)
    for line in warnings:
        warn(line)
    check_synthesis_budget(
        store, plan.frames, rq.out, "lower --frames or --distance, or synthesize it in shorter pieces"
    )
    graph_summary = {"sequences": graph.names, "transitions": len(graph.transitions), "params": graph.params}
    with result_folder(rq.out, log=log) as folder:
        return _make(store, rq, plan, steps, folder, graph_summary, timings, warnings, bar=bar, log=log, warn=warn)


def _check_before_work(store, rq: SynthesisRequest) -> None:
    """Refuse what needs no graph to refuse: the output folder, the key-frames, a length
    known before the search that would not fit, and sequences of different frame rates."""
    from surfanim.data.timing import common_rate

    check_output(rq.out, rq.replace)
    check_keys(store, list(rq.keys))
    if rq.target["frames"] is not None:  # the length is known before the search: refuse at once
        check_synthesis_budget(store, rq.target["frames"], rq.out, "lower --frames")
    common_rate({e.name: e.fps for e in store.entries}, str(store.path))


def _check_graph_keys(store, graph, keys) -> None:
    """Refuse an empty graph, consecutive key-frames of different characters that no
    transition may join, and a key-frame whose sequence the graph left out."""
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


def _make(
    store,
    rq: SynthesisRequest,
    plan: Plan,
    steps,
    folder: ResultFolder,
    graph_summary,
    timings,
    warnings,
    *,
    bar,
    log,
    warn,
) -> SynthesisResult:
    """Concatenate the plan into the staged result folder, measure it and write its files."""
    from surfanim.synthesis.quality import hard_change_warnings, quality_report

    t = time.perf_counter()
    seqs = {s: store.load_sequence(s) for s in {seg.sequence for seg in plan.segments}}
    seq, blends, streamed = _concatenate(plan, seqs, rq.name, folder, bar)
    timings["synthesis"] = time.perf_counter() - t
    centroids = seq.centroids()
    # The output's root is held where it plays an in-place clip, as the plan's is.
    still = {n for n, st in steps.items() if not st.any()}
    quality, velocity_changes = quality_report(seq, blends, plan, centroids, still=still)
    # Every cut and every jump over JUMP_FLAG_FACTOR x the baseline, by output frame.
    hard = hard_change_warnings(quality, blendable=seq.consistent_topology)
    measured = _measured_distance_warnings(rq, plan, quality)
    for line in hard + measured:
        warn(line)
    warnings = warnings + hard + measured
    if not seq.consistent_topology:
        log("note: the path's sequences do not share one connectivity (3D video): transitions are cuts, not blends")
    captures = per_frame = None
    if rq.four_dvt:
        captures, per_frame = _captures(store, plan, blends, seqs, seq, rq.view_size, bar=bar, log=log)

    def draw_path(path):
        from surfanim.synthesis.plots import plot_synthesis  # matplotlib: the optional 'plot' extra

        plot_synthesis(centroids, plan.segments, quality, velocity_changes, path)

    folder.add_sequence(seq)
    folder.add_picture("path.png", draw_path)
    if rq.video:
        timings["render"] = folder.add_video(seq, width=rq.width, height=rq.height, bar=bar)
    four_dvt = None
    if captures is not None:
        from surfanim.appearance.texture import write_4dvt

        assert per_frame is not None  # made with captures
        four_dvt = write_4dvt(
            folder.path, seq.vertices, seq.faces, per_frame, captures, seqs,
            size=rq.view_size, fps=seq.fps, bar=bar, camera=rq.camera,
        )  # fmt: skip
    result = SynthesisResult(
        rq, plan, tuple(blends), quality, graph_summary, timings,
        tuple(w.removeprefix("warning: ") for w in warnings), seq.consistent_topology, four_dvt,
    )  # fmt: skip
    result = folder.add_result(result)
    if streamed:  # in store/ now; the scratch copy goes before the rename
        import shutil

        shutil.rmtree(folder.path / SCRATCH)
    return result


def _concatenate(plan: Plan, seqs: dict, name: str, folder: ResultFolder, bar):
    """The new sequence, its blends, and whether its frames were streamed to the folder's
    scratch array (one connectivity: the frames go to disk, not to memory)."""
    from surfanim.synthesis.concat import concatenate

    frames_out = None
    if is_blendable(plan, seqs):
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
        seq, blends = concatenate(plan, seqs, name=name, progress=step, out=frames_out)
    return seq, blends, frames_out is not None


def _measured_distance_warnings(rq: SynthesisRequest, plan: Plan, quality: dict) -> list[str]:
    """The warning where the output's root misses both the distance asked and the plan's.

    The plan sums the source frames' root steps; the placed, blended output can differ (where
    the plan itself misses, reach_warnings or miss_warnings said so).
    """
    asked, measured = rq.target["distance"], quality["distance_root"]
    if asked is None or not (misses_distance(measured, asked) and misses_distance(measured, plan.distance)):
        return []
    return [
        f"warning: the synthesized motion's root covers {measured:.2f} m for {asked:g} m "
        f"asked ({plan.distance:.2f} m planned)"
    ]


def _captures(store, plan: Plan, blends, seqs: dict, seq, view_size: int, *, bar, log):
    """The multi-view captures the 4D Video Textures draw on and, per output frame, its
    source frames; the studio's sequences without a capture get one made."""
    from surfanim.appearance.texture import captures_for, frames_needed
    from surfanim.studio.capture import is_studio, studio_capture
    from surfanim.synthesis.sources import frame_sources

    if not seq.consistent_topology:
        raise ParameterError("four_dvt needs 4D video (one connectivity): the path's sequences have none", "four_dvt")
    per_frame = frame_sources(plan.segments, blends, {name: s.n_frames for name, s in seqs.items()})
    captures = captures_for(
        store, frames_needed(per_frame), seqs, size=view_size, bar=bar, log=log,
        make_missing=studio_capture, makes=is_studio,
    )  # fmt: skip
    return captures, per_frame
