"""``surfanim play DB --script S -o OUT``: a scripted interactive run, stored and rendered.

The script (:mod:`surfanim.parametric.script`) drives the controller of the database's 4D
Parametric Motion Graph; the output folder (assembled beside ``OUT`` and renamed into place,
like ``synthesize``) holds ``store/`` with the sequence, ``NAME.glb``, ``animation.mp4``,
``parameters.png`` (requested and achieved speed, direction, height over time) and
``report.json`` (transitions with their costs and query times, messages).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from surfanim.files import check_name, check_output
from surfanim.outputs import result_folder
from surfanim.parametric.commands import Scheduled
from surfanim.parametric.script import (
    achieved_parameters,
    check_commands,
    check_script,
    commands_reached,
    finite_report,
    frame_sources,
    layout_commands,
    plot_parameters,
)

__all__ = ["PlayRequest", "PlayResult", "run_play"]


@dataclass(frozen=True)
class PlayRequest:
    """A script to play and where to write its run; checked when made.

    Attributes
    ----------
    script : dict
        ``{"seconds": s, "commands": [{"t": seconds, ...}, ...]}``, or the list of commands
        (:func:`~surfanim.parametric.script.check_script`); kept as checked.
    out : Path
        The result folder: ``store/``, ``NAME.glb``, ``NAME.usdc``, ``animation.mp4``,
        ``parameters.png``, ``report.json`` (and ``animation_4dvt.mp4`` with ``four_dvt``).
    layout : dict, optional
        Spaces, links and roles; default the studio's layout for what the store holds.
    name : str
        The run's sequence name (a plain file name).
    video : bool
        Render ``animation.mp4``.
    width, height : int
        Video size, pixels.
    replace : bool
        Overwrite a non-empty ``out``.
    transition_options : dict, optional
        ``l_max`` (frames), ``du`` (weight per frame), ``lam`` (latency weight).
    four_dvt : bool
        Also ``animation_4dvt.mp4``, the run in its sources' multi-view video (4D Video
        Textures; sequences without a capture get one).
    view_size : int
        Capture image size of the 4D Video Textures, pixels.
    camera : {"follow", "fixed", "orbit"} or path, optional
        The 4D Video Textures' viewpoint.
    where : str
        What to name in messages about the script (its path).

    Raises
    ------
    InputError
        A bad script (an unknown key included), ``name`` not a plain file name.

    Examples
    --------
    >>> from surfanim.app import PlayRequest
    >>> PlayRequest([{"t": 1, "speed": 1.2}], "out/play").script["seconds"]
    4.0
    """

    script: Any
    out: Path
    layout: dict | None = None
    name: str = "play"
    video: bool = True
    width: int = 640
    height: int = 480
    replace: bool = False
    transition_options: dict | None = None
    four_dvt: bool = False
    view_size: int = 384
    camera: str | Path | None = None
    where: str = "script"

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        check_name(self.name)
        object.__setattr__(self, "script", check_script(self.script, self.where))


@dataclass(frozen=True)
class PlayResult:
    """What a scripted run made.

    Attributes
    ----------
    request : PlayRequest
        What was asked.
    frames : int
        Frames played.
    fps : float
        The run's frame rate (the data's).
    spaces : dict
        Per space: sources, parameter, its range and samples.
    links : list
        The pairs of linked spaces.
    transition_options : dict
        The options the transitions were found with.
    transitions : list of dict
        Each switch between spaces: when, from, to, its cost and query time.
    commands_reached : list of dict
        Per command, what the run achieved of it.
    messages : list of dict
        What the controller said (refused or clamped commands), with their times.
    tick_ms : dict
        Mean and largest controller tick, milliseconds.
    timings : dict
        Seconds per stage (``build``, ``controller``, ``render``, ``4dvt``).
    four_dvt : dict or None
        The 4D Video Textures' figures, with ``four_dvt``.
    files : tuple of str or None
        The result folder's files (set when the report is written).
    """

    request: PlayRequest
    frames: int
    fps: float
    spaces: dict
    links: list
    transition_options: dict
    transitions: list
    commands_reached: list
    messages: list
    tick_ms: dict
    timings: dict
    four_dvt: dict | None = None
    files: tuple[str, ...] | None = None

    def to_json(self) -> dict:
        """The report (``report.json``), strict JSON: a value that cannot be measured is null."""
        report = {
            "script": self.request.script,
            "frames": self.frames,
            "fps": self.fps,
            "spaces": self.spaces,
            "links": self.links,
            "transition_options": self.transition_options,
            "transitions": self.transitions,
            "commands_reached": self.commands_reached,
            "messages": self.messages,
            "tick_ms": self.tick_ms,
            "timings": self.timings,
        }
        if self.four_dvt is not None:
            report["4dvt"] = self.four_dvt
        report = finite_report(report)
        if self.files is not None:
            report["outputs"] = list(self.files)
        return report


def run_play(store, request: PlayRequest, *, bar=None, log=print) -> PlayResult:
    """Drive the character with the request's script and write the run as a result folder.

    Parameters
    ----------
    store : Store
        The database the parametric spaces are built from (and cached in).
    request : PlayRequest
        The script and the result folder.
    bar : callable, optional
        A progress-bar factory like :func:`surfanim.progress.bar` (the default).
    log : callable
        ``log(message)`` for notes.

    Returns
    -------
    PlayResult
        What was made; its ``to_json()`` is ``report.json``.

    Raises
    ------
    InputError
        A command the layout's graph does not take (:func:`check_commands`), ``out`` not
        empty without ``replace``, a layout the database cannot fill.
    MemoryLimitError
        The run would not fit in memory.
    """
    if bar is None:
        from surfanim.progress import bar
    rq = request
    _check_play(store, rq)
    played = _play(store, rq.script, rq.layout, rq.transition_options, bar=bar, log=log, where=rq.where)
    seq = _run_sequence(rq.name, played, rq.script)
    achieved = achieved_parameters(played.run["vertices"], played.fps)
    textures = _four_dvt_writer(store, played, rq.view_size, rq.camera, bar=bar, log=log) if rq.four_dvt else None
    result = _play_result(rq, played, achieved)
    for m in played.controller.messages:
        log(f"note: t={m['time_s']:.2f} s: {m['message']}")
    with result_folder(rq.out, log=log) as folder:
        return _write_play(folder, seq, played, achieved, result, textures, bar=bar)


def _check_play(store, rq: PlayRequest) -> None:
    """The checks before anything is read: the output, and the memory the run will take."""
    from surfanim.io.export import check_output_memory

    check_output(rq.out, rq.replace)
    entries = store.entries
    check_output_memory(  # before the graph is built: the run's length is known from the script
        int(np.ceil(rq.script["seconds"] * max((e.fps for e in entries), default=25.0))) + 1,
        max((e.vertices for e in entries), default=0),
        'shorten the script ("seconds")',
    )


@dataclass
class _Played:
    """A scripted run and what it was made with (:func:`_play`)."""

    sequences: dict
    graph: Any  # ParametricGraph
    roles: Any  # Roles
    controller: Any  # Controller, advanced through the script
    entries: list[Scheduled]
    run: dict  # run_script's
    timings: dict[str, float]

    @property
    def fps(self) -> float:
        return self.controller.fps

    @property
    def first(self):
        """The idle space's first source: the look (uv, texture, colours) the run is shown in."""
        return self.sequences[self.graph.spaces[self.roles.idle].spec.sources[0]]


def _play(
    store, script: dict, layout: dict | None, transition_options: dict | None, *, bar, log, where: str
) -> _Played:
    """Build the graph of ``layout`` (the studio's by default) and drive its controller with
    ``script``, its commands decoded (and refused whole if any is wrong) before the build."""
    from surfanim.parametric.build import build_parametric_graph
    from surfanim.parametric.controller import Controller, run_script

    timings: dict[str, float] = {}
    t = time.perf_counter()
    sequences = {n: store.load_sequence(n) for n in store.sequence_names}
    if layout is None:
        from surfanim.studio.layout import default_layout

        layout = default_layout(sequences)
    # Before the spaces are built (and cached in the store): decoded once, here.
    entries = check_commands(script["commands"], layout_commands(layout), where)
    graph, roles = build_parametric_graph(sequences, layout, bar=bar, log=log, store=store)
    timings["build"] = time.perf_counter() - t
    fps = float(next(iter(graph.spaces.values())).fps)
    controller = Controller(graph, roles, fps=fps, transition_options=dict(transition_options or {}))
    t = time.perf_counter()
    with bar(None, "controller", unit="frame") as step:
        run = run_script(controller, entries, script["seconds"], progress=step)
    timings["controller"] = time.perf_counter() - t
    return _Played(sequences, graph, roles, controller, entries, run, timings)


def _four_dvt_writer(store, played: _Played, view_size: int, camera, *, bar, log) -> Callable[[Path], dict]:
    """The captures of the source frames the run shows (made now for studio sequences that
    have none), and the writer of its 4D Video Textures into a folder (``write_4dvt``)."""
    from surfanim.appearance.texture import captures_for, frames_needed, write_4dvt
    from surfanim.studio.capture import is_studio, studio_capture

    run = played.run
    per_frame = frame_sources(played.graph, run["status"])
    captures = captures_for(
        store,
        frames_needed(per_frame),
        played.sequences,
        size=view_size,
        bar=bar,
        log=log,
        make_missing=studio_capture,
        makes=is_studio,
    )
    headings = np.array([s.heading for s in run["status"]])
    return lambda path: write_4dvt(
        path,
        run["vertices"],
        played.first.faces,
        per_frame,
        captures,
        played.sequences,
        size=view_size,
        fps=played.fps,
        headings=headings,
        bar=bar,
        camera=camera,
    )


def _write_play(folder, seq, played: _Played, achieved: dict, result: PlayResult, textures, *, bar) -> PlayResult:
    """Into the result folder: the run's sequence, its parameters' plot, its video and 4D
    Video Textures (``textures(path)``, if any) and the report. Returns the result written."""
    run, timings, rq = played.run, played.timings, result.request
    folder.add_sequence(seq)
    folder.add_picture(
        "parameters.png", lambda path: plot_parameters(run["requested"], run["status"], achieved, played.fps, path)
    )
    if rq.video:
        timings["render"] = folder.add_video(seq, width=rq.width, height=rq.height, bar=bar)
    if textures is not None:
        four_dvt = textures(folder.path)
        timings["4dvt"] = four_dvt["seconds"]
        result = dataclasses.replace(result, four_dvt=four_dvt)
    return folder.add_result(result)


def _run_sequence(name: str, played: _Played, script: dict):
    """The run as a MeshSequence, in the look (uv, texture, colours) of its idle source."""
    from surfanim.data.sequence import MeshSequence

    first = played.first
    return MeshSequence(
        name,
        played.run["vertices"],
        first.faces,
        fps=played.fps,
        uv=first.uv,
        uv_faces=first.uv_faces,
        texture=first.texture,
        colors=first.colors,  # the character's vertex colours (a rigged GLB's), shared by every space
        metadata={"source": "surfanim play", "script": script},
    )


def _play_result(rq: PlayRequest, played: _Played, achieved: dict) -> PlayResult:
    """The run's result (before its 4D Video Textures); the timings are kept by reference, so
    what is timed later still lands in it."""
    graph, controller, run, fps = played.graph, played.controller, played.run, played.fps
    ticks = np.array([s.tick_ms for s in run["status"][1:]])
    spaces = {
        n: {
            "sources": sp.spec.sources,
            "parameter": sp.spec.parameter,
            "range": sp.map.range if sp.map else None,
            "samples": sp.samples,
        }
        for n, sp in graph.spaces.items()
    }
    return PlayResult(
        rq,
        frames=len(run["vertices"]),
        fps=fps,
        spaces=spaces,
        links=sorted({tuple(sorted(k)) for k in graph.links}),
        transition_options=controller.transition_options,
        transitions=controller.transitions,
        commands_reached=commands_reached(played.entries, run["status"], achieved, graph, fps),
        messages=controller.messages,
        tick_ms={
            "mean": float(ticks.mean()) if len(ticks) else 0.0,
            "max": float(ticks.max()) if len(ticks) else 0.0,
        },
        timings=played.timings,
    )
